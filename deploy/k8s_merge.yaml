# The merge step of deploy/k8s_sweep.yaml: apply it once job/mpc-sweep has completed. It
# writes /results/merged (sweep.csv, sweep.md, plots, report.html and every case).
apiVersion: batch/v1
kind: Job
metadata:
  name: mpc-sweep-merge
spec:
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: merge
          image: mpc-testbed:latest
          workingDir: /app
          command: ["/bin/sh", "-c"]
          args:
            - mpc-testbed merge /results/shard-* --out /results/merged; [ $? -le 1 ]
          volumeMounts:
            - { name: results, mountPath: /results }
      volumes:
        - name: results
          persistentVolumeClaim: { claimName: mpc-sweep-results }
