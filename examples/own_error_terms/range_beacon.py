"""Range to a beacon: r = ‖R·X + t − a‖ − d (a UWB or radio ranging factor)."""

from slamjac import SE3_LEFT, Input, JacobianSpec, KernelSpec, euclidean, let

FAMILY = "beacon"
REFERENCES = "range-only factor of a beacon at a known position a (not in the notes)"


def range_residual(R, t, X, a, d):
    """r = ‖X_w − a‖ − d with X_w = R·X + t (X in the body frame, a in the world frame)."""
    diff = let("diff", R * X + t - a)
    return [diff.norm() - d[0]]


KERNELS = (
    KernelSpec(
        name="RangeBeaconError",
        family=FAMILY,
        summary="Range error r = ‖R·X + t − a‖ − d to a beacon at a",
        conventions="Residual predicted − measured. J_pose = ∂r/∂δξ for T ← Exp(δξ)·T, "
                    "δξ = [δω; δv]; J_a = ∂r/∂a for a ← a + δa.",
        inputs=(Input("R", "rotation", (3, 3), "body → world rotation"),
                Input("t", "vector", (3,), "body → world translation"),
                Input("X", "vector", (3,), "antenna position in the body frame"),
                Input("a", "vector", (3,), "beacon position in the world frame"),
                Input("d", "scalar", (), "measured range")),
        residual=range_residual,
        jacobians=(JacobianSpec("J_pose", ("R", "t"), SE3_LEFT, "∂r/∂δξ"),
                   JacobianSpec("J_a", ("a",), euclidean(3), "∂r/∂a")),
        preconditions="R·X + t ≠ a (the range's gradient is undefined at the beacon).",
    ),
)
