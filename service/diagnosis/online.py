"""``OnlineCdi``: the CDI as the daemon runs it, once per cycle after the estimator (SPEC §3,
CDI contract "Runtime API").

    cdi = OnlineCdi.load(path, n_joints, period_s)   # ConfigError on a bad/mismatching file
    cdi.update(tau_ext_hat)     # features of the last l samples → r_k → diagnoser → (κ*, ι)
    cdi.prediction, cdi.decision, cdi.confidence, cdi.reset()

Per cycle: push τ̂_d into the feature ring; once the window is full and above the detection
gate, the selected features (``features.IncrementalFeatures``), the classifier's probabilities
(``classifier.ForwardPass``) and r_k = argmax; then the online diagnoser
(``diagnoser.OnlineDiagnoser``). All arrays are preallocated at load; nothing is read from
disk, logged, timed or allocated inside ``update``.

Backends: ``"jit"`` (default) runs the cycle as numba kernels over one arena
(``compiled.CycleArena``; the diagnoser is then a ``compiled.CompiledDiagnoser``);
``"numpy"`` is the reference, the same arithmetic in numpy and Python floats, which the
compiled cycle reproduces bit for bit (tests/unit/diagnosis/test_compiled_cdi.py).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from safehrc.codes import CLASSES, COLLISION, CONTACT, FREE
from safehrc.diagnosis import gate_rows
from safehrc.diagnosis.classifier import MODEL_VERSION, ForwardPass, read_npz
from safehrc.diagnosis.compiled import CompiledDiagnoser, CycleArena
from safehrc.diagnosis.diagnoser import DiagnoserModel, OnlineDiagnoser, Rule
from safehrc.diagnosis.features import IncrementalFeatures, parse_feature
from safehrc.diagnosis.kernels import GATED_BIT, INVALID_BIT
from safehrc.errors import ConfigError

if TYPE_CHECKING:
    from safehrc.config import CdiConfig, DaemonConfig


BACKENDS = ("jit", "numpy")


class OnlineCdi:
    """Online collision detection and identification over τ̂_d (n joints) at period T.

    ``backend`` (module doc): ``"jit"`` takes over the state of ``features`` and ``forward``
    into its arena and replaces ``diagnoser`` by a ``CompiledDiagnoser`` of it; ``"numpy"``
    uses them as they are.
    """

    def __init__(
        self,
        meta: dict[str, Any],
        forward: ForwardPass,
        diagnoser: OnlineDiagnoser,
        features: IncrementalFeatures,
        use_gate: bool = True,
        backend: str = "jit",
    ) -> None:
        if backend not in BACKENDS:
            raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
        self.backend = backend
        self.meta = meta
        self.forward = forward
        self.diagnoser: OnlineDiagnoser | CompiledDiagnoser = diagnoser
        self.features = features
        self.prediction = FREE
        """r_k: this cycle's classifier output (FREE until the window is full)."""
        self.proba: NDArray[np.float64] = np.array([0.0, 0.0, 1.0])
        """p(r | window) of this cycle (a preallocated array, overwritten every cycle)."""
        self.invalid_input = False
        """True if τ̂_d was not finite this cycle (the prediction is then FREE)."""
        gate = meta.get("gate") if use_gate else None
        width = gate_rows(gate["window_ms"], meta["period_s"]) if gate else 0
        self._gate_width = min(width, features.window)
        self._gate_level = np.asarray(gate["level_nm"], dtype=np.float64) if gate else None
        self._gate_abs = np.zeros((features.n_joints, max(1, self._gate_width)))
        self._gate_peak = np.zeros(features.n_joints)
        self.gated = False
        """True if this cycle's window was below the detection gate (prediction FREE)."""
        self._cycle: CycleArena | None = None
        if backend == "jit":
            self.diagnoser = CompiledDiagnoser(diagnoser)
            self._cycle = CycleArena(
                features, forward, self.diagnoser, self._gate_level, self._gate_width
            )
            self.proba = self._cycle.proba

    # ---------------------------------------------------------------- construction
    @classmethod
    def load(
        cls,
        path: str | Path,
        n_joints: int,
        period_s: float,
        config: CdiConfig | None = None,
        backend: str = "jit",
    ) -> OnlineCdi:
        """Load a model file written by ``safehrc train fit``; check it fits this robot and T.

        ``config`` (the daemon's ``cdi:`` section) chooses the diagnoser rule, s and
        thresholds; without it: the Bayesian rule, s from the model file, no threshold.
        ``backend``: see the module doc.
        """
        file = str(path)
        arrays, meta = read_npz(path)
        window = _check_meta(meta, file, n_joints, period_s)
        forward = ForwardPass(arrays, meta["model"], file)
        names = meta["features"]
        if forward.n_features != len(names):
            raise ConfigError(
                file, "meta.features", f"{forward.n_features} names (scaler size)", len(names)
            )
        features = IncrementalFeatures(names, n_joints, window, 1.0 / float(meta["period_s"]))
        dmodel = _diagnoser_model(meta, file)
        s = int(meta["diagnoser"].get("s", 5))
        rule: Rule = "bayes"
        votes = (4, 2)
        min_confidence = 0.0
        contact_hold_ms = 0.0
        if config is not None:
            s, rule = config.s, config.rule
            votes = (config.collision_votes, config.contact_votes)
            min_confidence = config.min_confidence
            contact_hold_ms = config.contact_hold_ms
        diagnoser = OnlineDiagnoser(
            dmodel,
            period_s,
            window,
            s=s,
            rule=rule,
            collision_votes=votes[0],
            contact_votes=votes[1],
            min_confidence=min_confidence,
            contact_hold_ms=contact_hold_ms,
        )
        use_gate = config.gate if config is not None else True
        return cls(meta, forward, diagnoser, features, use_gate, backend)

    # ---------------------------------------------------------------- the cycle
    def update(self, tau_ext_hat: NDArray[np.floating]) -> int:
        """One cycle: τ̂_d (n,) [N·m] in; returns κ* (also ``decision``)."""
        if self._cycle is not None:
            r = self._cycle.step(tau_ext_hat)
            self.prediction = (r >> 2) & 3
            self.gated = (r & GATED_BIT) != 0
            self.invalid_input = (r & INVALID_BIT) != 0
            return r & 3
        feats = self.features
        feats.push(tau_ext_hat)
        prediction = FREE
        self.invalid_input = False
        self.gated = False
        if feats.full and self._gate_level is not None:
            # detection gate: below free motion's level on every joint, nothing to identify
            recent = feats.window_view()[:, -self._gate_width :]
            np.abs(recent, out=self._gate_abs)
            np.max(self._gate_abs, axis=1, out=self._gate_peak)
            self.gated = bool(np.all(self._gate_peak <= self._gate_level))  # NaN: not quiet
        if feats.full and not self.gated:
            p = self.forward.proba(feats.compute())
            self.proba = p
            p0, p1, p2 = float(p[0]), float(p[1]), float(p[2])
            if math.isnan(p0 + p1 + p2):
                self.invalid_input = True
            elif p0 >= p1 and p0 >= p2:
                prediction = COLLISION
            elif p1 >= p2:
                prediction = CONTACT
        self.prediction = prediction
        return self.diagnoser.update(prediction)

    @property
    def decision(self) -> int:
        """κ*: the online diagnoser's class code (safehrc.codes.CLASSES)."""
        return self.diagnoser.decision

    @property
    def confidence(self) -> float:
        """ι = p(κ* | R, b), (4.6)."""
        return self.diagnoser.confidence

    @property
    def bias_ms(self) -> float:
        """Time since the current run of non-free predictions began [ms]; −1 = none (the
        diagnoser adds each class's onset lag to it)."""
        return self.diagnoser.bias_ms

    def reset(self) -> None:
        """Clear the window and the prediction history (after an operator reset)."""
        self.features.reset()
        self.diagnoser.reset()
        self.prediction = FREE


def _check_meta(meta: dict[str, Any], file: str, n_joints: int, period_s: float) -> int:
    """Version, classes, window, period and joints of the model against this robot."""
    if meta.get("version") != MODEL_VERSION:
        raise ConfigError(
            file, "meta.version", f"model file version {MODEL_VERSION}", meta.get("version")
        )
    if tuple(meta.get("classes", ())) != CLASSES:
        raise ConfigError(file, "meta.classes", f"the classes {list(CLASSES)}", meta.get("classes"))
    window = meta.get("window")
    if not isinstance(window, int) or window < 4 or window % 2:
        raise ConfigError(file, "meta.window", "an even window length ≥ 4", window)
    model_period = meta.get("period_s")
    if not isinstance(model_period, int | float) or abs(model_period - period_s) > 1e-9:
        raise ConfigError(
            file,
            "meta.period_s",
            f"the daemon's period {period_s:g} s (retrain at this rate)",
            model_period,
        )
    joints = meta.get("joints")
    if not isinstance(joints, list) or len(joints) != n_joints:
        raise ConfigError(file, "meta.joints", f"a model for {n_joints} joints", joints)
    names = meta.get("features")
    if not isinstance(names, list) or not names:
        raise ConfigError(file, "meta.features", "a non-empty list of feature names", names)
    for i, name in enumerate(names):
        try:
            k, _ = parse_feature(str(name))
        except ValueError:
            raise ConfigError(file, f"meta.features[{i}]", "a name like j2.mean", name) from None
        if k >= n_joints:
            raise ConfigError(file, f"meta.features[{i}]", f"a joint ≤ {n_joints}", name)
    if not isinstance(meta.get("model"), dict):
        raise ConfigError(file, "meta.model", "a model description", meta.get("model"))
    if not isinstance(meta.get("diagnoser"), dict):
        raise ConfigError(file, "meta.diagnoser", "diagnoser likelihoods", meta.get("diagnoser"))
    return window


def _diagnoser_model(meta: dict[str, Any], file: str) -> DiagnoserModel:
    d = meta["diagnoser"]
    try:
        model = DiagnoserModel(
            bias_ms=tuple(float(b) for b in d["bias_ms"]),
            likelihood=tuple(
                tuple(tuple(float(p) for p in row) for row in m) for m in d["likelihood"]
            ),
            prior=tuple(float(p) for p in d["prior"]),
            onset_lag_ms=_lags(d.get("onset_lag_ms", 0.0)),
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise ConfigError(file, "meta.diagnoser", "bias_ms, likelihood, prior", str(exc)) from None
    problem = model.check()
    if problem:
        raise ConfigError(file, "meta.diagnoser", problem, "an inconsistent table")
    return model


def _lags(value: Any) -> tuple[float, float]:
    """onset_lag_ms: [collision, contact] (a single number applies to both)."""
    if isinstance(value, int | float):
        return float(value), float(value)
    collision, contact = value
    return float(collision), float(contact)


def load_cdi(config: DaemonConfig) -> OnlineCdi | None:
    """The CDI of ``cdi.model`` (None when ``cdi.enabled`` is false); ConfigError (key
    ``cdi.model``) when the file does not fit the robot, the rate or ``cdi.signal``."""
    if not config.cdi.enabled:
        return None
    file = config.source or "<config>"
    try:
        cdi = OnlineCdi.load(
            config.resolve(config.cdi.model), config.dof, config.period_s, config.cdi
        )
    except ConfigError as exc:
        raise ConfigError(file, "cdi.model", f"a usable model ({exc})", config.cdi.model) from None
    trained_on = model_signal(cdi.meta)
    if trained_on != config.cdi.signal:
        raise ConfigError(
            file,
            "cdi.model",
            f"a model trained on the {config.cdi.signal} signal (cdi.signal)",
            f"{config.cdi.model}, trained on the {trained_on} signal",
        )
    return cdi


def model_signal(meta: dict[str, Any]) -> str:
    """The signal a model was trained on (``meta.signal``: estimate | sensor; model files
    without it were trained on the observer's estimate)."""
    return str(meta.get("signal", "estimate"))
