"""One hinge, one saturated actuator with implicit velocity damping: MuJoCo and MJX differ.

A general actuator (force = ctrl - kd v, force range +-1 N m) on a free hinge (armature 0.1),
driven far into saturation, one implicitfast step of 1 ms from 0.01 rad/s: native MuJoCo drops a
clipped actuator from the implicit derivative (the velocity grows by force / inertia whatever
kd is); MJX keeps it (the step acts as if the hinge had kd x dt more inertia).

    python experiments/implicit_clamp.py
"""

import jax
import mujoco
from mujoco import mjx

xml = """<mujoco><option timestep="0.001" integrator="implicitfast" gravity="0 0 0"/>
<worldbody><body><joint name="j" type="hinge" armature="0.1"/><geom size="0.01" mass="0.001"/></body></worldbody>
<actuator><general joint="j" biastype="affine" biasprm="0 0 -KD" forcerange="-1 1" forcelimited="true"
 ctrllimited="false"/></actuator></mujoco>"""
for kd in (0.0, 600.0):
    m = mujoco.MjModel.from_xml_string(xml.replace("KD", str(kd)))
    d = mujoco.MjData(m)
    d.qvel[0] = 0.01
    d.ctrl[0] = 1000.0
    mujoco.mj_step(m, d)
    mx = mjx.put_model(m)
    dx = mjx.make_data(m).replace(qvel=jax.numpy.array([0.01]), ctrl=jax.numpy.array([1000.0]))
    dx = mjx.step(mx, dx)
    print("kd", kd, "native dv", d.qvel[0] - 0.01, "mjx dv", float(dx.qvel[0]) - 0.01, "force", d.actuator_force[0])
