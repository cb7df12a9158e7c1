"""The configuration's sections of the algorithms: the observer, the controller and the
constraints (SPEC §2, §4), each key declared once with its type, default, unit, bounds and
meaning (``schema.param``). ``config.sections`` holds the rest and the whole ``DaemonConfig``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from safehrc.schema import param


@dataclass(frozen=True)
class IsmoConfig:
    """Gains of the discrete-time ISMO (SPEC §2, (3.6)/(3.8)/(3.39)/(3.15)); Γ1 = gamma1 I,
    Γ2 = gamma2 I. Names as Tab. 3.5; defaults designed for T = 1 ms (``estimation.ismo``)."""

    epsilon_s: float = param(190.0, units="rad/s²", gt=0, doc="ε_s: amplitude of v2 (3.39)")
    rho_s: float = param(240.0, units="rad/s", gt=0, doc="ϱ_s: s-manifold gain of v1 (3.39)")
    alpha_s: float = param(10.0, units="rad/s", ge=0, doc="α_s: e1 gain of v1 and of (3.8)")
    gamma1: float = param(112.0, units="1/s", gt=0, doc="Γ1 = gamma1 I (3.6), (3.8)")
    gamma2: float = param(60.0, units="1/s", ge=0, doc="Γ2 = gamma2 I (3.6)")
    delta_e: float = param(0.2, units="rad", gt=0, doc="δ_e: boundary layer of e1 (3.39)")
    delta_s: float = param(
        0.4, units="rad", gt=0, doc="δ_s: boundary layer of s; s-loop gain (ϱ_s + ‖x̂2‖)/δ_s"
    )
    delta_u: float = param(1.0, units="rad/s", gt=0, doc="δ_u: boundary layer of v1")
    tau_f_s: float = param(0.010, units="s", gt=0, doc="τ_f of the equivalent-control filter")
    discretization: Literal["implicit", "euler"] = param(
        "implicit", doc="implicit: s-loop solved implicitly (any gain); euler: the thesis' scheme"
    )
    equivalent_control: Literal["injection", "v2"] = param(
        "injection", doc="what (3.15) filters: the whole injection Γ2 v1 + v2, or v2 alone"
    )
    feedback: bool = param(True, doc="feed d̂ back into the x̂2 channel (velocity unbiased)")
    step_band_rad_s2: float = param(
        3.0, units="rad/s²", ge=0, doc="dead-zone band of the step-tracking output; 0 = off"
    )
    step_tau_s: float = param(0.001, units="s", gt=0, doc="time constant of the step filter")
    step_lead: float = param(
        1.0,
        ge=0,
        le=1,
        doc="share of Γ2 v1 + v2 in the step filter's input: 1 = fastest (≈ 30 % overshoot on "
        "an ideal step), 0.5 ≈ no overshoot (+3 ms)",
    )
    step_capture_band_rad_s2: float = param(
        6.0,
        units="rad/s²",
        ge=0,
        doc="step capture: once the step filter leaves d̂ by more than this (0 = off, else at "
        "least step_band_rad_s2), the step stage's band halves each period, so the output "
        "closes on the step",
    )
    step_capture_tau_s: float = param(
        0.02, units="s", gt=0, doc="time constant of the band's return after a capture"
    )
    step_reversal_s: float = param(
        0.0,
        units="s",
        ge=0,
        le=0.1,
        doc="after a joint's x̂2 changes sign, its step filter restarts from d̂ every period for "
        "this long (the output is d̂) unless it leads d̂ by more than the capture band (a step): "
        "the plant's Coulomb friction flips there, at the motion's peak acceleration; 0 = off",
    )
    smooth_band_rad_s2: float = param(
        0.2, units="rad/s²", ge=0, doc="leash of the output smoother around d̂; 0 = off"
    )
    smooth_tau_s: float = param(0.02, units="s", gt=0, doc="time constant of the smoother")
    smooth_trend_tau_s: float = param(
        0.1,
        units="s",
        ge=0,
        doc="time constant of the smoother's slope estimate (Holt's trend: ramps without "
        "lag); 0 = first-order smoother",
    )
    initial: Literal["measured", "zero"] = param(
        "measured", doc="x̂(0): from the first encoder samples, or zero (the thesis)"
    )
    velocity_bound_rad_s: float = param(
        10.0, units="rad/s", gt=0, doc="‖q̇‖ bound over which the stability rule is checked"
    )


@dataclass(frozen=True)
class MomentumConfig:
    """Generalised momentum observer (De Luca/Haddadin; SPEC §2), the baseline."""

    k_o: float = param(100.0, units="1/s", gt=0, doc="K_O = k_o I: bandwidth of r")
    velocity: Literal["filtered_difference", "ismo"] = param(
        "filtered_difference", doc="q̇ source: filtered encoder difference or the ISMO's x̂2"
    )


@dataclass(frozen=True)
class FrictionEstimateConfig:
    """F̂(q̇) = F_c tanh(q̇/δ) + F_v q̇ in the observers (``models.friction``); empty = none."""

    coulomb_nm: tuple[float, ...] = param((), units="N·m", ge=0, doc="F_c per joint")
    viscous_nms: tuple[float, ...] = param((), units="N·m·s/rad", ge=0, doc="F_v per joint")
    smoothing_rad_s: float = param(0.01, units="rad/s", gt=0, doc="δ of the tanh")


@dataclass(frozen=True)
class ObserverConfig:
    kind: Literal["finite_difference", "ismo", "momentum"] = param(
        "ismo",
        doc="ismo: integral sliding mode observer (q̂̇, τ̂_d); momentum: momentum observer "
        "(τ̂_d, q̂̇ from its velocity source); finite_difference: q̂̇ only",
    )
    velocity_filter_s: float = param(
        0.005, units="s", gt=0, doc="first-order low-pass on the encoder difference"
    )
    ismo: IsmoConfig = param(IsmoConfig())
    momentum: MomentumConfig = param(MomentumConfig())
    friction: FrictionEstimateConfig = param(FrictionEstimateConfig())


@dataclass(frozen=True)
class SuperTwistingConfig:
    """Adaptive super-twisting controller (SPEC §4: (5.28), (5.7), (5.8), (5.25)); defaults are
    the dissertation's Sec. 5.5 gains. A = alpha I, ϱ_i = rho, Γ(0) = gamma_initial I."""

    c: float = param(50.0, units="1/s", gt=0, doc="c of σ = ė + c e (5.8)")
    alpha: float = param(2.0, units="rad^½/s^{3/2}", gt=0, doc="α_i of A (5.7)")
    sqrt_layer: float = param(
        0.01,
        ge=0,
        units="rad/s",
        doc="ε: |σ|^½ sgn σ → σ/(|σ| + ε)^½, finite gain α/√ε at σ = 0 against q̂̇ noise "
        "(0 = (5.7) as printed)",
    )
    rho: float = param(50.0, ge=0, doc="ϱ_i of the adaptive law (5.25)")
    sigma0: float = param(0.2, units="rad/s", gt=0, doc="σ0: boundary layer of ‖σ‖ (5.25)")
    kappa: float = param(0.01, units="1/s", ge=0, doc="κ: decay of γ inside the layer (5.25)")
    gamma_initial: float = param(5.0, units="rad/s³", ge=0, doc="γ_i(0) (not given in Ch. 5)")
    gamma_min: float = param(
        1.0, ge=0, doc="lower clamp of γ_i: (5.25) can drive γ to 0, which drops the integral"
    )
    gamma_max: float = param(1.0e4, gt=0, doc="upper clamp of γ_i (γ bounded by construction)")
    anti_windup: bool = param(
        True, doc="freeze ∫sgn σ and γ of a joint whose torque is at its limit and pushing on"
    )
    feedforward_tau_ext: bool = param(
        True, doc="subtract the observer's τ̂_d from τ (the lumped disturbance, SPEC §2)"
    )


@dataclass(frozen=True)
class SlidingModeConfig:
    """First-order SMC with a boundary layer (baseline): u = −k sat(σ/φ), σ = ė + c e."""

    c: float = param(50.0, units="1/s", gt=0, doc="c of σ = ė + c e")
    k: float = param(20.0, units="rad/s²", gt=0, doc="switching gain")
    boundary_layer: float = param(
        0.5, units="rad/s", gt=0, doc="φ of sat(σ/φ); linear gain k/φ on σ inside the layer"
    )
    feedforward_tau_ext: bool = param(True, doc="subtract the observer's τ̂_d from τ")


@dataclass(frozen=True)
class CbfConfig:
    """CBF-QP safety filter on the computed-torque PD (baseline), a QP per cycle (daqp).

    For every constraint h(q) ≤ 0 (relative degree 2, exponential CBF):
    −ḧ − k1 ḣ − k0 (h + margin) ≥ 0 with q̈ = M̂⁻¹(τ − Ĉq̇ − Ĝ + τ̂_d)."""

    k0: float = param(400.0, units="1/s²", gt=0, doc="k0 of the exponential CBF")
    k1: float = param(40.0, units="1/s", gt=0, doc="k1 of the exponential CBF")
    use_margin: bool = param(True, doc="barrier on h + margin (the safe set S) instead of H")
    feedforward_tau_ext: bool = param(True, doc="τ̂_d in the barrier's model of q̈")


ControllerKind = Literal["pd", "super_twisting", "smc", "cbf_pd"]


@dataclass(frozen=True)
class ControllerConfig:
    kind: ControllerKind = param(
        "pd",
        doc="pd: computed-torque PD (3.44); super_twisting: adaptive ST (5.28); smc: first-order "
        "SMC baseline; cbf_pd: CBF-QP safety filter on the PD",
    )
    kp: float = param(200.0, units="1/s²", gt=0, doc="K_P = kp I (3.44)")
    kd: float = param(36.0, units="1/s", gt=0, doc="K_D = kd I (3.44)")
    rate_limit_nm_per_cycle: float = param(
        5.0, units="N·m", gt=0, doc="max change of τ_c per cycle (sanitize)"
    )
    super_twisting: SuperTwistingConfig = param(SuperTwistingConfig())
    smc: SlidingModeConfig = param(SlidingModeConfig())
    cbf: CbfConfig = param(CbfConfig())


@dataclass(frozen=True)
class LinearConstraint:
    omega: tuple[float, ...] = param(doc="ω of h(q) = ωᵀq + bias ≤ 0")
    bias: float = param(doc="ω̄ [rad]")
    margin: float = param(0.0, ge=0, units="rad", doc="δ: safe set ωᵀq + ω̄ + δ ≤ 0")


@dataclass(frozen=True)
class CartesianConstraint:
    """Keep-out half-space for a point of a link: h(q) = normalᵀ p(q) − offset ≤ 0 (the normal
    points into the keep-out zone), linearised each cycle through FK and the Jacobian."""

    link: str = param(doc="frame name in the robot model (a URDF link, e.g. flange)")
    normal: tuple[float, float, float] = param(doc="unit normal into the keep-out zone")
    offset: float = param(units="m", doc="plane: normalᵀ p = offset")
    margin: float = param(0.0, ge=0, units="m", doc="δ: safe set h + δ ≤ 0")


@dataclass(frozen=True)
class ConstraintsConfig:
    linear: tuple[LinearConstraint, ...] = param((), doc="joint-space constraints ωᵀq + bias ≤ 0")
    cartesian: tuple[CartesianConstraint, ...] = param(
        (), doc="Cartesian keep-out planes for a frame of the robot"
    )
    band: float = param(
        0.15,
        ge=0,
        units="rad",
        doc="smooth hand-over band inside S, in units of ωᵀq: the reference slows down over "
        "this distance before the boundary (0 = the plain projection of SPEC §4)",
    )
    cartesian_band: float = param(
        0.02, ge=0, units="m", doc="the same hand-over band for the Cartesian constraints"
    )
    cartesian_iterations: int = param(
        2, ge=1, le=10, doc="Gauss-Newton steps of the Cartesian linearisation per cycle"
    )
