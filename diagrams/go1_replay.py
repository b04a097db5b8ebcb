"""Replay a Go1 point-foot reference on the full Go1 in Meshcat (issue 12 §5).

The feet come from the plan, the trunk from the body pose (the body coordinate
is the CoM of everything but the lower legs), the joints from the analytic leg
IK (:func:`cimpc_drake.robots.go1_kinematics.full_configuration`). The full
plant is only drawn (never simulated): positions are published knot by knot
into a Meshcat recording, written as a static HTML page.
"""

from __future__ import annotations

import numpy as np


def full_trajectory(ref) -> tuple[np.ndarray, bool]:
    """(K, 19) full-plant configurations of a point-foot reference's knots, and whether
    every foot was reachable."""
    from cimpc_drake.robots.go1_kinematics import full_configuration

    if ref.q.ndim != 2 or ref.q.shape[1] != 18:
        raise ValueError(f"reference: a Go1 point-foot reference has 18 coordinates, got {ref.q.shape[1]} "
                         f"(robot {ref.robot!r})")
    out, ok = [], True
    for q in ref.q:
        qf, r = full_configuration(q)
        out.append(qf)
        ok &= r
    return np.array(out), bool(ok)


def record_reference(ref, path, *, terrain=None, cycles: int = 1, meshcat=None) -> dict:
    """Write a static Meshcat page of ``ref`` replayed on the full Go1 (``cycles`` times when
    periodic). Returns ``{"file", "bytes", "duration_s", "reachable"}``."""
    from pydrake.geometry import Meshcat, MeshcatParams, MeshcatVisualizer, MeshcatVisualizerParams, Role
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
    from pydrake.systems.framework import DiagramBuilder

    from cimpc_drake.robots import go1

    if not isinstance(cycles, int) or cycles < 1:
        raise ValueError(f"cycles must be a positive integer, got {cycles!r}")
    q, reachable = full_trajectory(ref)
    if ref.periodic and cycles > 1:
        T = ref.T
        parts = [q[: T + 1]]
        for c in range(1, cycles):
            qc = q[1: T + 1].copy()
            qc[:, 4:7] += c * np.asarray(ref.stride)[:3]
            parts.append(qc)
        q = np.concatenate(parts)
    builder = DiagramBuilder()
    plant, sg = AddMultibodyPlantSceneGraph(builder, 0.0)
    go1.make_go1_plant(plant=plant)
    if terrain is not None:
        terrain.add_to_plant(plant, friction=1.0)
    plant.Finalize()
    own = meshcat is None
    if own:
        meshcat = Meshcat(MeshcatParams(host="localhost", port=0))
    vis = MeshcatVisualizer.AddToBuilder(builder, sg, meshcat, MeshcatVisualizerParams(role=Role.kIllustration))
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    pctx = plant.GetMyMutableContextFromRoot(ctx)
    meshcat.SetCameraPose([1.2, -1.4, 0.8], [0.1, 0.0, 0.2])
    vis.StartRecording(set_transforms_while_recording=False)
    for k, qk in enumerate(q):
        ctx.SetTime(k * ref.h)
        plant.SetPositions(pctx, qk)
        diagram.ForcedPublish(ctx)
    vis.StopRecording()
    vis.PublishRecording()
    html = meshcat.StaticHtml()
    with open(path, "w") as fh:
        fh.write(html)
    return {"file": str(path), "bytes": len(html.encode()), "duration_s": (len(q) - 1) * ref.h,
            "reachable": reachable}
