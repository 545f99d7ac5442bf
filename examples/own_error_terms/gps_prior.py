"""Position prior with a lever arm: r = t + R·l − g (a GPS antenna l off the body origin)."""

from slamjac import SE3_RIGHT, HandFormulaSpec, Input, JacobianSpec, KernelSpec, euclidean, lie

FAMILY = "gps"
REFERENCES = "GNSS position factor with the antenna's lever arm l in the body frame (not in the notes)"


def gps_residual(R, t, l, g):
    """r = t + R·l − g: where the antenna is predicted minus where the receiver says it is."""
    return t + R * l - g


KERNELS = (
    KernelSpec(
        name="GpsLeverArmPrior", family=FAMILY, residual=gps_residual,
        summary="Position prior r = t + R·l − g of an antenna at lever arm l",
        conventions="Residual predicted − measured, in the world frame. J_pose = ∂r/∂δξ for "
                    "T ← T·Exp(δξ), δξ = [δω; δv] (body-frame perturbation); J_l = ∂r/∂l for "
                    "l ← l + δl (lever-arm calibration).",
        inputs=(Input("R", "rotation", (3, 3), "body → world rotation"),
                Input("t", "vector", (3,), "body origin in the world frame"),
                Input("l", "vector", (3,), "antenna position in the body frame (lever arm)"),
                Input("g", "vector", (3,), "measured antenna position in the world frame")),
        jacobians=(JacobianSpec("J_pose", ("R", "t"), SE3_RIGHT, "∂r/∂δξ"),
                   JacobianSpec("J_l", ("l",), euclidean(3), "∂r/∂l")),
    ),
)


# Hand-derived Jacobians (T ← T·Exp(δξ) moves the antenna by R·(δω × l) + R·δv), for `slamjac audit`.
HAND_FORMULAS = (
    HandFormulaSpec("GpsLeverArmPrior", "J_pose", lambda R, t, l, g: (-R * lie.hat(l)).row_join(R),
                    references="by hand, [−R·[l]×, R]"),
    HandFormulaSpec("GpsLeverArmPrior", "J_l", lambda R, t, l, g: R, references="by hand, R"),
)
