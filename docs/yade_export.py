"""Write a YADE simulation's contact network for mesoloop (run inside YADE).

YADE has no standard export of contacts, so this script defines one that
``mesoloop.network.formats`` reads as format ``yade``::

    yade_particles.csv   iter,id,x,y,radius          every sphere, each export
    yade_contacts.csv    iter,id1,id2,fn,fs          every real interaction, each export

``iter`` is ``O.iter`` at the export (the frame's step). The sample is 2D-like: spheres
with centres in the plane z = 0 and ``blockedDOFs = "zXY"`` (no motion out of the plane,
rotation about z only). ``fn`` is ``normalForce . normal`` (compression positive: YADE's
``normalForce`` is ``kn * penetration * normal``, the normal from id1 to id2); ``fs`` is the
force of id2 on id1 along ``t = (-n_y, n_x)``: YADE applies ``-(normalForce + shearForce)``
to id1, so ``fs = -shearForce . t``. A contact with a body that is not a sphere (a wall,
a facet) is written with ``id2 = -1``, mesoloop's convention for a wall.

Use: ``yade -n -x docs/yade_export.py`` (writes into the current folder), or copy
``export()`` into your own script and call it from a ``PyRunner``.
"""

import os

# asked before the star import, which rebinds __name__ to "yade" (seen in YADE 2023.02a)
_RUN_AS_SCRIPT = __name__ == "__main__"

from yade import *  # noqa: E402,F403  O, utils, Sphere and the engines: run inside YADE

PARTICLES = "yade_particles.csv"
CONTACTS = "yade_contacts.csv"


def _append(path, header, rows):
    new = not os.path.exists(path)
    with open(path, "a") as fh:
        if new:
            fh.write(header + "\n")
        fh.writelines(rows)


def export(folder="."):
    """Append the current iteration's spheres and interactions to the two CSV files."""
    step = O.iter
    spheres = [b for b in O.bodies if b is not None and isinstance(b.shape, Sphere)]
    ids = {b.id for b in spheres}
    _append(os.path.join(folder, PARTICLES), "iter,id,x,y,radius",
            [f"{step},{b.id},{b.state.pos[0]!r},{b.state.pos[1]!r},{b.shape.radius!r}\n"
             for b in spheres])
    rows = []
    for i in O.interactions:
        if not i.isReal:
            continue
        n = i.geom.normal
        t = (-n[1], n[0])
        fn = i.phys.normalForce.dot(n)
        fs = -(i.phys.shearForce[0] * t[0] + i.phys.shearForce[1] * t[1])
        a, b = i.id1, i.id2
        if a not in ids:
            # keep the sphere first and its wall second; swapping the pair flips both n
            # and the force, so fn and fs are the same seen from either side
            a, b = b, a
        rows.append(f"{step},{a},{b if b in ids else -1},{fn!r},{fs!r}\n")
    _append(os.path.join(folder, CONTACTS), "iter,id1,id2,fn,fs", rows)


def _demo():
    """200 spheres (2D-like, frictional) settling into a box under gravity, exported every
    6000 iterations until at rest (YADE's unbalanced force below 1e-8, 10 frames at least):
    a pile with contacts in every direction, hence loops.

    The demo's spheres do not rotate either (``blockedDOFs = "zXYZ"``): free to roll, the
    pile crept for a time that varied from run to run (60,000 to over 600,000 iterations,
    the same script in the same YADE), so it sometimes never came to rest within the
    script's 100 exports; without rotation it is at rest (unbalanced force about 1e-10)
    after the first 10 exports in every run tried. Without rolling, a friction angle of
    0.5 rad stood the pile in arches with few loops (about 60); 0.15 rad gives about 115."""
    import random

    random.seed(1)
    O.materials.append(FrictMat(young=1e8, poisson=0.3, frictionAngle=0.15, density=2600))
    # floor and two side walls, 0.3 m apart
    O.bodies.append(utils.box((0.15, -0.05, 0), (0.25, 0.05, 0.1), fixed=True))
    O.bodies.append(utils.box((-0.05, 0.4, 0), (0.05, 0.45, 0.1), fixed=True))
    O.bodies.append(utils.box((0.35, 0.4, 0), (0.05, 0.45, 0.1), fixed=True))
    for k in range(200):
        row, col = divmod(k, 11)
        r = random.uniform(0.008, 0.012)
        x = 0.02 + 0.026 * col + (0.013 if row % 2 else 0.0)
        s = utils.sphere((x, 0.015 + 0.026 * row, 0), r)
        s.state.blockedDOFs = "zXYZ"
        O.bodies.append(s)
    O.engines = [
        ForceResetter(),
        InsertionSortCollider([Bo1_Sphere_Aabb(), Bo1_Box_Aabb()]),
        InteractionLoop([Ig2_Sphere_Sphere_ScGeom(), Ig2_Box_Sphere_ScGeom()],
                        [Ip2_FrictMat_FrictMat_FrictPhys()],
                        [Law2_ScGeom_FrictPhys_CundallStrack()]),
        GlobalStiffnessTimeStepper(timestepSafetyCoefficient=0.8),
        NewtonIntegrator(gravity=(0, -9.81, 0), damping=0.4),
    ]
    # export every 6000 iterations until the pile is at rest (at least 10 frames)
    for k in range(100):
        O.run(6000, True)
        export()
        if k >= 9 and utils.unbalancedForce() < 1e-8:
            break


if _RUN_AS_SCRIPT:
    _demo()
