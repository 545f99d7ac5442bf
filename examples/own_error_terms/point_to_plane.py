"""LiDAR point-to-plane error r = nᵀ(R·p + t) − d (ICP against a map plane n·x = d)."""

from sympy import Matrix

from slamjac import SE3_LEFT, SE3_RIGHT, HandFormulaSpec, Input, JacobianSpec, KernelSpec, let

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


# Hand-derived Jacobians, judged by `slamjac audit` against what slamjac derives.
def hand_J_pose_left(R, t, p, n, d):
    """[(q × n)ᵀ, nᵀ]: under T ← Exp(δξ)·T the point q = R·p + t moves by δω × q + δv."""
    q = R * p + t
    return q.cross(n).T.row_join(n.T)


def hand_J_pose_right(R, t, p, n, d):
    """[(p × m)ᵀ, mᵀ], m = Rᵀn: under T ← T·Exp(δξ), q moves by R·(δω × p) + R·δv."""
    m = R.T * n
    w = p.cross(m)
    # DELIBERATE SIGN SLIP (README.md): entry [0, 3] should be +m[0]; the audit names it
    return Matrix([[w[0], w[1], w[2], -m[0], m[1], m[2]]])


HAND_FORMULAS = (
    HandFormulaSpec("PointToPlaneSe3Left", "J_pose", hand_J_pose_left,
                    references="by hand, δq = δω × q + δv", alternatives=("PointToPlaneSe3Right",)),
    HandFormulaSpec("PointToPlaneSe3Right", "J_pose", hand_J_pose_right,
                    references="by hand, δq = R·(δω × p) + R·δv", alternatives=("PointToPlaneSe3Left",)),
)
