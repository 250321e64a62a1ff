# A sweep as a Kubernetes Indexed Job: one pod per shard, the index in JOB_COMPLETION_INDEX
# (0-based, set by Kubernetes for completionMode: Indexed), every shard writing its own folder
# on a shared volume; then the merge Job below.
#
#   kubectl apply -f deploy/k8s_sweep.yaml
#   kubectl wait --for=condition=complete job/mpc-sweep --timeout=2h
#   kubectl apply -f deploy/k8s_merge.yaml
#
# The image holds the mpc-testbed binary and the worlds/ and assets/ folders (under /app).
# A pod that is evicted keeps its finished cases; its restart runs with --resume.
apiVersion: batch/v1
kind: Job
metadata:
  name: mpc-sweep
spec:
  completions: 8
  parallelism: 8
  completionMode: Indexed
  backoffLimitPerIndex: 2
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: sweep
          image: mpc-testbed:latest
          workingDir: /app
          command: ["/bin/sh", "-c"]
          args:
            - >
              mpc-testbed sweep worlds/satellite_rendezvous.toml
              --controllers nmpc,ampc
              --grid model.mismatch.link.base.mass=0.5:2.0:7
              --grid model.mismatch.link.link1.mass=0.7:1.3:7
              --jobs 2 --shard env/8 --resume
              --out /results/shard-$JOB_COMPLETION_INDEX;
              code=$?; [ $code -le 1 ]
          resources:
            requests: { cpu: "2" }
          volumeMounts:
            - { name: results, mountPath: /results }
      volumes:
        - name: results
          persistentVolumeClaim: { claimName: mpc-sweep-results }
