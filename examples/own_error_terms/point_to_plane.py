"""LiDAR point-to-plane error r = nᵀ(R·p + t) − d (ICP against a map plane n·x = d)."""

from slamjac import SE3_LEFT, SE3_RIGHT, Input, JacobianSpec, KernelSpec, let

FAMILY = "lidar"
REFERENCES = "point-to-plane ICP residual against a plane nᵀx = d of the map (not in the notes)"

_INPUTS = (Input("R", "rotation", (3, 3), "scan → map rotation"),
           Input("t", "vector", (3,), "scan → map translation"),
           Input("p", "vector", (3,), "LiDAR point in the scan frame"),
           Input("n", "vector", (3,), "unit normal of the map plane"),
           Input("d", "scalar", (), "plane offset: the plane is nᵀx = d"))


def point_to_plane(R, t, p, n, d):
    """r = nᵀ·q − d with q = R·p + t, the point in the map frame."""
    q = let("q", R * p + t)
    return n.T * q - d


def _kernel(name, retraction, update):
    return KernelSpec(
        name=name, family=FAMILY, inputs=_INPUTS, residual=point_to_plane,
        summary=f"Point-to-plane error r = nᵀ(R·p + t) − d, pose perturbed {update}",
        conventions=f"Signed distance of the transformed point to the plane. J_pose = ∂r/∂δξ, "
                    f"δξ = [δω; δv], for {update}.",
        jacobians=(JacobianSpec("J_pose", ("R", "t"), retraction, "∂r/∂δξ"),),
        preconditions="n is a unit vector (else r is the distance scaled by ‖n‖).")


KERNELS = (_kernel("PointToPlaneSe3Left", SE3_LEFT, "on the left, T ← Exp(δξ)·T"),
           _kernel("PointToPlaneSe3Right", SE3_RIGHT, "on the right, T ← T·Exp(δξ)"))
