"""The pipeline of ``safehrc train fit``: feature selection, model validation, test and export
of the CDI classifier and the diagnoser's likelihoods (SPEC §3; dissertation Sec. 4.3–4.4).

Steps, on a data set file of the CDI contract (``safehrc train dataset``):

1. Features (``features.batch_features``) of every window. *Training windows* are the b = l
   event windows and the free windows, random and hard (SPEC §3; ``training.windows``);
   *b-windows* are the event windows at the data set's biases (``meta.biases_ms``).
2. Selection on the training split only (Sec. 4.3.2; ``selection``): Spearman correlation
   between the 18 n features and ReliefF importance (a small numpy ReliefF, ``selection.relieff``
   — skrebate's builds an N × N distance matrix, 6 GB at this size). X⁺ = all features, X* =
   selected, X⁻ = the dissertation's minimum set (X*'s feature kinds on its most important joint
   only).
3. Model grid of Tab. 4.1 with k-fold cross-validation by group (StratifiedGroupKFold: the
   windows of one event never fall on both sides), for X⁺, X*, X⁻; a table like Tab. 4.2 (best
   CV accuracy per family × feature set). ``--grid full`` is Tab. 4.1 (hours on 2 cores),
   ``medium`` a thinned Tab. 4.1, ``reduced`` (default, tests) a handful of models.
4. The chosen model — the best CV score among the families that export exactly
   (``classifier.EXPORTABLE``: MLP, LDA; kNN and SVM are validated but not exportable, see
   ``classifier``), ties within ``--tie-tolerance`` going to fewer features — is refitted on
   the whole training split, with ``--early-windows visible`` (default) also on the event
   windows at b < l that pass the runtime's detection gate (``early_windows``; the
   dissertation's b = l only: ``none``), class-balanced to 1:1:2 (``fit_balanced``); test
   accuracy (b = l and the random free windows: the dissertation's test set), per-class
   confusion matrix and accuracy vs b (Fig. 4.7) on the test split, and the share of the hard
   free test windows (``training.windows.hard_free``) it calls free.
5. Diagnoser likelihoods p(r | C, b) (Sec. 4.4.2): confusion matrices of *out-of-fold*
   predictions on the training split (5 folds by group; each fold's model fitted on the other
   folds' training windows, predicting the fold's b-windows and free windows), Laplace-smoothed;
   the free row is the same at every b; each fold's model is fitted as the final one. The
   test split stays untouched for the report.
   ``onset_lag_ms`` = per class (collision, contact), the median bias of the first non-free
   out-of-fold prediction of its events.
6. Export (``classifier.write_npz``, byte-reproducible) + JSON report + plot of accuracy vs b.

Deterministic: ``--seed`` fixes the folds, ReliefF's sample and the models' initialisation;
the same data set and arguments give a bit-identical model file. Module-level imports stay
light (the CLI imports this module at start); scikit-learn is imported inside functions.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from safehrc.codes import CLASSES, COLLISION, CONTACT, FREE
from safehrc.diagnosis.training.dataset import Dataset, dataset_signal, load_dataset
from safehrc.diagnosis.training.gate import detection_gate, early_windows
from safehrc.errors import ConfigError

FAMILIES = ("lda", "knn", "svm", "mlp")
LIKELIHOOD_FOLDS = 5
LAPLACE_ALPHA = 1.0

FloatArray = NDArray[np.float64]


# ---------------------------------------------------------------- model grids (Tab. 4.1)
def model_grid(name: str) -> list[dict[str, Any]]:
    """Model configurations: {"family": …, hyper-parameters} (Tab. 4.1 for ``full``)."""
    if name == "full":
        lda = [{"family": "lda", "solver": s} for s in ("svd", "lsqr", "eigen")]
        knn = [
            {"family": "knn", "k": k, "metric": m}
            for k in range(2, 81)
            for m in ("canberra", "chebyshev", "euclidean", "manhattan", "minkowski")
        ]
        svm = [
            {"family": "svm", "C": round(10.0**e, 6), "kernel": kern}
            for e in np.round(np.arange(-3.0, 3.0001, 0.2), 1)
            for kern in ("linear", "rbf", "sigmoid")
        ]
        mlp = [
            {"family": "mlp", "hidden": h, "activation": a}
            for h in range(2, 101, 2)
            for a in ("identity", "logistic", "tanh", "relu")
        ]
        return lda + knn + svm + mlp
    if name == "medium":  # Tab. 4.1 thinned to fit ≈ 15 min on 2 cores (the shipped model)
        return (
            [{"family": "lda", "solver": s} for s in ("svd", "lsqr", "eigen")]
            + [
                {"family": "knn", "k": k, "metric": m}
                for k in (5, 10, 20)
                for m in ("canberra", "euclidean")
            ]
            + [{"family": "svm", "C": c, "kernel": "rbf"} for c in (1.0, 10.0, 100.0)]
            + [
                {"family": "mlp", "hidden": h, "activation": a}
                for h, a in ((48, "logistic"), (32, "relu"), (100, "tanh"))
            ]
        )
    if name == "reduced":
        return [
            {"family": "lda", "solver": "svd"},
            {"family": "knn", "k": 5, "metric": "euclidean"},
            {"family": "svm", "C": 10.0, "kernel": "rbf"},
            {"family": "mlp", "hidden": 16, "activation": "relu"},
            {"family": "mlp", "hidden": 48, "activation": "logistic"},
        ]
    raise ValueError(f"unknown grid {name!r}")


def make_classifier(spec: dict[str, Any], seed: int) -> Any:
    """A fresh scikit-learn Pipeline(StandardScaler, model) for one grid entry."""
    from sklearn.discriminant_analysis import LinearDiscriminantAnalysis
    from sklearn.neighbors import KNeighborsClassifier
    from sklearn.neural_network import MLPClassifier
    from sklearn.pipeline import Pipeline
    from sklearn.preprocessing import StandardScaler
    from sklearn.svm import SVC

    family = spec["family"]
    model: Any
    if family == "lda":
        model = LinearDiscriminantAnalysis(solver=spec["solver"])
    elif family == "knn":
        model = KNeighborsClassifier(n_neighbors=spec["k"], metric=spec["metric"])
    elif family == "svm":
        model = SVC(C=spec["C"], kernel=spec["kernel"], random_state=seed)
    elif family == "mlp":
        model = MLPClassifier(
            hidden_layer_sizes=(spec["hidden"],),
            activation=spec["activation"],
            max_iter=400,
            random_state=seed,
        )
    else:
        raise ValueError(f"unknown family {family!r}")
    return Pipeline([("scale", StandardScaler()), ("model", model)])


def describe(spec: dict[str, Any]) -> str:
    """'mlp(48, logistic)' — the hyper-parameters in Tab. 4.1's order."""
    values = [str(v) for k, v in spec.items() if k != "family"]
    return f"{spec['family']}({', '.join(values)})"


# ---------------------------------------------------------------- validation
def cross_validate(
    features: FloatArray,
    label: NDArray[np.integer],
    group: NDArray[np.integer],
    grid: Sequence[dict[str, Any]],
    folds: int,
    seed: int,
    jobs: int,
    log: Any,
) -> list[dict[str, Any]]:
    """Mean/std k-fold CV accuracy of every grid entry (folds by group, stratified)."""
    from sklearn.model_selection import StratifiedGroupKFold, cross_val_score

    cv = StratifiedGroupKFold(n_splits=folds, shuffle=True, random_state=seed)
    splits = list(cv.split(features, label, group))
    results = []
    for spec in grid:
        t0 = time.perf_counter()
        try:
            scores = cross_val_score(
                make_classifier(spec, seed),
                features,
                label,
                cv=splits,
                n_jobs=jobs,
                error_score="raise",
            )
            mean, std = float(np.mean(scores)), float(np.std(scores))
        except (ValueError, np.linalg.LinAlgError) as exc:  # e.g. a singular LDA covariance
            log(f"  {describe(spec)}: failed ({exc})")
            mean, std = float("nan"), float("nan")
        results.append(
            {"spec": spec, "score": mean, "std": std, "seconds": time.perf_counter() - t0}
        )
        log(
            f"  {describe(spec):32s} {mean * 100:6.2f} % ± {std * 100:4.2f}"
            f"  ({results[-1]['seconds']:.1f} s)"
        )
    return results


def choose(
    table: dict[str, list[dict[str, Any]]], sizes: dict[str, int], tolerance: float
) -> tuple[str, dict[str, Any], float]:
    """Best exportable (feature set, spec) by CV score; ties within ``tolerance`` go to fewer
    features, then LDA before MLP, then fewer hidden units."""
    from safehrc.diagnosis.classifier import EXPORTABLE

    rows = [
        (fs, r["spec"], r["score"])
        for fs, results in table.items()
        for r in results
        if r["spec"]["family"] in EXPORTABLE and np.isfinite(r["score"])
    ]
    if not rows:
        raise ConfigError(
            "--grid", "", "at least one exportable model (mlp, lda) that fits", "none"
        )
    best = max(score for _, _, score in rows)
    near = [row for row in rows if row[2] >= best - tolerance]
    near.sort(
        key=lambda r: (sizes[r[0]], EXPORTABLE.index(r[1]["family"]), r[1].get("hidden", 0), -r[2])
    )
    return near[0]


def confusion(true: NDArray[np.integer], pred: NDArray[np.integer]) -> NDArray[np.int64]:
    """counts[C, r] over the three classes."""
    m = np.zeros((3, 3), dtype=np.int64)
    np.add.at(m, (true.astype(np.intp), pred.astype(np.intp)), 1)
    return m


def accuracy_vs_bias(
    pred: NDArray[np.integer], ds: Dataset, rows: NDArray[np.bool_], free_pred: NDArray[np.integer]
) -> list[dict[str, Any]]:
    """Fig. 4.7: per b, accuracy on the event windows at b, and with the free windows added."""
    out = []
    free_ok = int(np.sum(free_pred == FREE))
    for b in sorted(set(ds.bias_ms[rows].tolist())):
        at = ds.bias_ms[rows] == b
        ok = pred[at] == ds.label[rows][at]
        out.append(
            {
                "bias_ms": int(b),
                "n_events": int(at.sum()),
                "event_accuracy": float(ok.mean()),
                "collision_accuracy": _class_accuracy(pred[at], ds.label[rows][at], COLLISION),
                "contact_accuracy": _class_accuracy(pred[at], ds.label[rows][at], CONTACT),
                "accuracy_with_free": float((ok.sum() + free_ok) / (at.sum() + free_pred.size)),
            }
        )
    return out


def _class_accuracy(pred: NDArray[np.integer], true: NDArray[np.integer], c: int) -> float:
    mask = true == c
    return float(np.mean(pred[mask] == c)) if mask.any() else float("nan")


def diagnoser_likelihoods(
    spec: dict[str, Any],
    x_all: FloatArray,
    ds: Dataset,
    seed: int,
    log: Any,
    fit_mask: NDArray[np.bool_] | None = None,
    members: int = 1,
    jobs: int = 1,
) -> dict[str, Any]:
    """Out-of-fold confusion matrices at each b on the training split (module doc, step 5);
    each fold's model is fitted as the shipped one is (``members`` seeds), on ``fit_mask``
    (default: the training windows) within the other folds."""
    from sklearn.model_selection import StratifiedGroupKFold

    train = ds.split == 0
    mask = ds.training_window if fit_mask is None else fit_mask
    fit_rows = np.flatnonzero(train & mask)
    cv = StratifiedGroupKFold(n_splits=LIKELIHOOD_FOLDS, shuffle=True, random_state=seed + 1)
    oof = np.full(ds.label.shape, -1, dtype=np.int64)
    for k, (fit_idx, held_idx) in enumerate(
        cv.split(fit_rows, ds.label[fit_rows], ds.group[fit_rows])
    ):
        held_groups = np.unique(ds.group[fit_rows[held_idx]])
        est = fit_members(
            spec, seed, members, x_all[fit_rows[fit_idx]], ds.label[fit_rows[fit_idx]], jobs
        )
        predict = train & np.isin(ds.group, held_groups)
        oof[predict] = est.predict(x_all[predict])
        log(f"  likelihood fold {k + 1}/{LIKELIHOOD_FOLDS}: {int(predict.sum())} windows")
    return likelihood_tables(oof, ds, train)


def likelihood_tables(
    pred: NDArray[np.integer], ds: Dataset, rows: NDArray[np.bool_]
) -> dict[str, Any]:
    """Confusion counts / likelihoods per b from predictions ``pred`` on ``rows``; onset lag."""
    from safehrc.diagnosis.diagnoser import likelihood_from_counts

    done = rows & (pred >= 0)
    events = done & ds.event
    free = done & (ds.label == FREE)
    free_counts = np.bincount(pred[free], minlength=3)
    biases = sorted(set(ds.bias_ms[events].tolist()))
    counts = []
    for b in biases:
        at = events & (ds.bias_ms == b)
        m = confusion(ds.label[at], pred[at])
        m[FREE] = free_counts
        counts.append(m)
    lik = likelihood_from_counts(np.array(counts), LAPLACE_ALPHA)
    lags, detected = [], []
    for c in (COLLISION, CONTACT):
        first: list[int] = []
        for g in np.unique(ds.group[events & (ds.label == c)]):
            at = events & (ds.group == g)
            hits = ds.bias_ms[at][pred[at] != FREE]
            if hits.size:
                first.append(int(hits.min()))
        lags.append(float(np.median(first)) if first else 0.0)
        detected.append(len(first))
    n_events = int(np.unique(ds.group[events]).size)
    return {
        "bias_ms": [float(b) for b in biases],
        "likelihood": lik.tolist(),
        "counts": np.array(counts).tolist(),
        "onset_lag_ms": lags,
        "events": n_events,
        "events_ever_detected": sum(detected),
    }


def fit(args: argparse.Namespace, log: Any) -> dict[str, Any]:
    """Selection, validation, test, likelihoods, export; returns the report (JSON-able)."""
    import warnings

    from sklearn.exceptions import ConvergenceWarning

    with warnings.catch_warnings():
        # MLPs at max_iter: the CV score judges them; the warning is noise in a grid of hundreds
        warnings.simplefilter("ignore", ConvergenceWarning)
        return _fit(args, log)


def _fit(args: argparse.Namespace, log: Any) -> dict[str, Any]:
    from safehrc.diagnosis import selection
    from safehrc.diagnosis.classifier import export_ensemble, write_npz
    from safehrc.diagnosis.features import batch_features, feature_names

    ds = load_dataset(args.dataset)
    period_s = float(ds.meta.get("period_s", 0.001))
    log(f"data set {ds.path}: {ds.label.size} windows, l = {ds.window}, {ds.n_joints} joints")
    t0 = time.perf_counter()
    x_all = batch_features(ds.windows, 1.0 / period_s)
    names = feature_names(ds.n_joints)
    log(f"features: {x_all.shape[1]} per window ({time.perf_counter() - t0:.1f} s)")
    if not np.all(np.isfinite(x_all)):
        raise ConfigError(ds.path, "windows", "finite τ̂_d samples", "NaN/inf in some window")

    train = (ds.split == 0) & ds.training_window
    test = (ds.split == 1) & ds.training_window & ~ds.hard_free  # SPEC's test set
    hard_test = (ds.split == 1) & ds.hard_free
    x_train, y_train, g_train = x_all[train], ds.label[train], ds.group[train]
    counts = {c: int(np.sum(y_train == i)) for i, c in enumerate(CLASSES)}
    log(f"training windows: {counts}; test windows: {int(test.sum())}")

    t0 = time.perf_counter()
    sel = selection.select_features(
        x_train,
        y_train,
        names,
        ds.n_joints,
        seed=args.seed,
        rho_max=args.rho_max,
        relief_samples=args.relief_samples,
        relief_neighbors=args.relief_neighbors,
    )
    log(
        f"selection ({time.perf_counter() - t0:.1f} s): X* = {len(sel.star)} features "
        f"{sel.star_kinds} on joints {[k + 1 for k in sel.star_joints]}; X⁻ = {len(sel.minus)}"
    )
    sets = {"plus": list(names), "star": sel.star, "minus": sel.minus}
    columns = {fs: [names.index(n) for n in cols] for fs, cols in sets.items()}

    grid = model_grid(args.grid)
    table: dict[str, list[dict[str, Any]]] = {}
    for fs in ("plus", "star", "minus"):
        if args.feature_set not in ("auto", fs):
            continue
        log(f"CV {args.folds}-fold, {fs} ({len(sets[fs])} features), {len(grid)} models:")
        table[fs] = cross_validate(
            x_train[:, columns[fs]], y_train, g_train, grid, args.folds, args.seed, args.jobs, log
        )
    fs, spec, cv_score = choose(table, {k: len(v) for k, v in sets.items()}, args.tie_tolerance)
    log(f"chosen: {describe(spec)} on {fs} (CV {cv_score * 100:.2f} %)")

    cols = columns[fs]
    gate = detection_gate(ds, period_s, uniform_only=args.gate_on == "uniform")
    fit_mask = ds.training_window.copy()
    if args.early_windows == "visible":
        fit_mask |= early_windows(ds, gate, period_s)
    fit_rows = (ds.split == 0) & fit_mask
    fit_counts = {c: int(np.sum(ds.label[fit_rows] == i)) for i, c in enumerate(CLASSES)}
    log(f"final fit ({args.early_windows} early windows): {fit_counts}")
    if args.members > 1 and spec["family"] != "mlp":
        expected = f"1 for the chosen {describe(spec)} (ensembles are of MLPs)"
        raise ConfigError("--members", "", expected, args.members)
    x_fit, y_fit = x_all[fit_rows][:, cols], ds.label[fit_rows]
    est = fit_members(spec, args.seed, args.members, x_fit, y_fit, args.jobs)
    test_pred = est.predict(x_all[test][:, cols])
    hard_ok = est.predict(x_all[hard_test][:, cols]) == FREE if hard_test.any() else None
    test_conf = confusion(ds.label[test], test_pred)
    b_rows = (ds.split == 1) & ds.event
    b_pred = est.predict(x_all[b_rows][:, cols])
    free_test = test & (ds.label == FREE)
    curve = accuracy_vs_bias(b_pred, ds, b_rows, test_pred[ds.label[test] == FREE])

    log("diagnoser likelihoods (out-of-fold on the training split):")
    lik = diagnoser_likelihoods(
        spec, x_all[:, cols], ds, args.seed, log, fit_mask, args.members, args.jobs
    )
    prior = np.array([counts[c] for c in CLASSES], dtype=np.float64)
    prior /= prior.sum()
    test_pred_all = np.full(ds.label.shape, -1, dtype=np.int64)
    test_pred_all[b_rows] = b_pred
    test_pred_all[free_test] = test_pred[ds.label[test] == FREE]
    test_lik = likelihood_tables(test_pred_all, ds, ds.split == 1)

    from safehrc.diagnosis.diagnoser import rule_confidences

    b50 = _nearest(lik["bias_ms"], 50.0)
    confidences = rule_confidences(lik["likelihood"][b50], prior.tolist())

    arrays, model_entry = export_ensemble(est.members)
    model_entry["spec"] = spec
    meta = {
        "version": 1,
        "classes": list(CLASSES),
        "window": ds.window,
        "period_s": period_s,
        "joints": list(ds.meta.get("joints", [f"joint{k + 1}" for k in range(ds.n_joints)])),
        "features": [names[c] for c in cols],
        "feature_set": fs,
        "model": model_entry,
        "diagnoser": {
            "s": 5,
            "bias_ms": lik["bias_ms"],
            "likelihood": lik["likelihood"],
            "prior": prior.tolist(),
            "onset_lag_ms": lik["onset_lag_ms"],
            "counts": lik["counts"],
            "measured_on": f"out-of-fold predictions ({LIKELIHOOD_FOLDS} folds by group) on the "
            "training split's b-windows and free windows; Laplace α = 1",
        },
        "gate": gate,
        "signal": dataset_signal(ds.meta),
        "early_windows": args.early_windows,
        "cv_accuracy": cv_score,
        "test_accuracy": float(np.trace(test_conf) / test_conf.sum()),
        "dataset_sha256": ds.sha256,
        "dataset_meta": {
            k: ds.meta.get(k) for k in ("config", "config_sha256", "seed", "created_by")
        },
        "seed": args.seed,
        "trained_by": trained_by(args),
    }
    write_npz(args.out, arrays, meta)
    log(f"wrote {args.out} ({Path(args.out).stat().st_size} bytes)")

    row_norm = test_conf / np.maximum(test_conf.sum(axis=1, keepdims=True), 1)
    return {
        "dataset": ds.path,
        "dataset_sha256": ds.sha256,
        "windows": int(ds.label.size),
        "training_windows": counts,
        "final_fit_windows": fit_counts,
        "test_windows": {c: int(np.sum(ds.label[test] == i)) for i, c in enumerate(CLASSES)},
        "selection": sel.report(),
        "feature_sets": {k: len(v) for k, v in sets.items()},
        "cv": {k: [{**r, "model": describe(r["spec"])} for r in v] for k, v in table.items()},
        "table_4_2": tab_4_2(table),
        "chosen": {"model": describe(spec), "feature_set": fs, "cv_accuracy": cv_score},
        "test": {
            "accuracy": float(np.trace(test_conf) / test_conf.sum()),
            "confusion_counts": test_conf.tolist(),
            "confusion_row_normalised": row_norm.tolist(),
            "per_class_accuracy": {c: float(row_norm[i, i]) for i, c in enumerate(CLASSES)},
            "hard_free_windows": int(hard_test.sum()),
            "hard_free_accuracy": float(np.mean(hard_ok)) if hard_ok is not None else None,
        },
        "accuracy_vs_bias": curve,
        "diagnoser": {
            "onset_lag_ms": lik["onset_lag_ms"],
            "events_ever_detected_oof": [lik["events_ever_detected"], lik["events"]],
            "algorithm1_confidence_at_50ms": confidences,
            "likelihood_at_50ms": lik["likelihood"][b50],
            "test_split_likelihood_at_50ms": test_lik["likelihood"][
                _nearest(test_lik["bias_ms"], 50.0)
            ],
            "test_split_onset_lag_ms": test_lik["onset_lag_ms"],
        },
        "model_file": {"path": args.out, "bytes": Path(args.out).stat().st_size},
        "trained_by": trained_by(args),
    }


MEMBER_SEED_STRIDE = 1000
"""Seeds of an ensemble's members: seed, seed + 1000, … (``member_seeds``)."""


def _nearest(grid: Sequence[float], value: float) -> int:
    return int(np.argmin(np.abs(np.asarray(grid) - value)))


CLASS_SHARES = (0.25, 0.25, 0.5)
"""Class totals of a balanced fit: collision : contact : free = 1 : 1 : 2 (SPEC §3)."""


def member_seeds(seed: int, members: int) -> list[int]:
    """Seeds of an ensemble's members: ``seed`` first, so that one member is the single model."""
    return [seed + MEMBER_SEED_STRIDE * k for k in range(members)]


def fit_members(
    spec: dict[str, Any],
    seed: int,
    members: int,
    x: FloatArray,
    y: NDArray[np.integer],
    jobs: int = 1,
) -> Any:
    """The chosen model fitted as ``fit_balanced`` does, as an ``Ensemble`` of ``members``
    pipelines that differ only in their seed (``members`` = 1: the single model; ``jobs``
    processes, the result does not depend on it)."""
    from joblib import Parallel, delayed

    from safehrc.diagnosis.classifier import Ensemble

    seeds = member_seeds(seed, members)
    if members == 1 or jobs == 1:
        fitted = [fit_balanced(make_classifier(spec, s), x, y) for s in seeds]
    else:
        fitted = Parallel(n_jobs=min(jobs, members))(
            delayed(fit_balanced)(make_classifier(spec, s), x, y) for s in seeds
        )
    return Ensemble(list(fitted))


def fit_balanced(est: Any, x: FloatArray, y: NDArray[np.integer]) -> Any:
    """Fit a ``make_classifier`` pipeline with per-window weights that give the classes the
    ``CLASS_SHARES`` totals (early windows multiply the event windows ~10×); a model without
    sample weights (LDA) is fitted unweighted."""
    import inspect

    model = est.named_steps["model"]
    counts = np.bincount(np.asarray(y, dtype=np.intp), minlength=3).astype(np.float64)
    if "sample_weight" not in inspect.signature(model.fit).parameters or np.any(counts == 0):
        return est.fit(x, y)
    share = np.asarray(CLASS_SHARES) / (counts / counts.sum())
    return est.fit(x, y, model__sample_weight=share[np.asarray(y, dtype=np.intp)])


def trained_by(args: argparse.Namespace) -> str:
    """The command line that determines the model (not --out/--report/--plot/--jobs)."""
    parts = ["safehrc train fit", f"--dataset {args.dataset}", f"--grid {args.grid}"]
    parts += [f"--folds {args.folds}", f"--seed {args.seed}", f"--feature-set {args.feature_set}"]
    parts += [f"--tie-tolerance {args.tie_tolerance:g}", f"--relief-samples {args.relief_samples}"]
    parts += [f"--relief-neighbors {args.relief_neighbors}", f"--rho-max {args.rho_max:g}"]
    parts += [f"--early-windows {args.early_windows}"]
    if args.gate_on != "all":  # named only when set: models fitted before the option match
        parts += [f"--gate-on {args.gate_on}"]
    if args.members != 1:
        parts += [f"--members {args.members}"]
    return " ".join(parts)


def tab_4_2(table: dict[str, list[dict[str, Any]]]) -> list[dict[str, Any]]:
    """Best CV accuracy per family and feature set, with its hyper-parameters (Tab. 4.2)."""
    rows = []
    for family in FAMILIES:
        row: dict[str, Any] = {"family": family}
        for fs, results in table.items():
            mine = [r for r in results if r["spec"]["family"] == family and np.isfinite(r["score"])]
            if mine:
                best = max(mine, key=lambda r: r["score"])
                row[fs] = {"score": best["score"], "model": describe(best["spec"])}
        rows.append(row)
    return rows
