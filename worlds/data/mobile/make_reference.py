"""Writes reference.csv: the stand-in reference of the mobile-robot worlds (ours, not paper 004's,
whose reference equations were not recovered). The unicycle x' = v cos th, y' = v sin th,
th' = w from (0, 0, 0) driven by
    v_r(t) = 0.375 - 0.125 cos(2 pi t / 35)   m/s    (in [0.25, 0.5])
    w_r(t) = 0.6 sin(2 pi t / 35)             rad/s  (|w_r| <= 0.6 < 1)
integrated by RK4 at 1 ms, sampled every 50 ms to 72 s (70 s run + the longest horizon's preview).
It stays inside x in [-0.2, 10] m, y in [-1.3, 1.4] m (paper 004's plot range: x in [-2, 10],
y in [-2, 3]). tests/mobile.rs checks the file against the model's own RK4 integration."""
import math

def inputs(t):
    return 0.375 - 0.125 * math.cos(2 * math.pi * t / 35), 0.6 * math.sin(2 * math.pi * t / 35)

def rate(s, t):
    v, w = inputs(t)
    return (v * math.cos(s[2]), v * math.sin(s[2]), w)

def rk4(s, t, h):
    k1 = rate(s, t)
    k2 = rate([s[i] + h / 2 * k1[i] for i in range(3)], t + h / 2)
    k3 = rate([s[i] + h / 2 * k2[i] for i in range(3)], t + h / 2)
    k4 = rate([s[i] + h * k3[i] for i in range(3)], t + h)
    return [s[i] + h / 6 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]) for i in range(3)]

s = [0.0, 0.0, 0.0]
with open("reference.csv", "w") as f:
    f.write("t,base.x,base.y,base.yaw,v.u,omega.u\n")
    for k in range(72 * 20 + 1):
        t = k * 0.05
        v, w = inputs(t)
        f.write(f"{t:.2f},{s[0]:.10f},{s[1]:.10f},{s[2]:.10f},{v:.10f},{w:.10f}\n")
        for j in range(50):
            s = rk4(s, t + j * 0.001, 0.001)
