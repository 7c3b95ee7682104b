"""A run's checkpoint: taken from its stepper, checked and restored (docs/model.md §8.6-§8.8).

``checkpoint_of`` gathers everything that continues a run exactly (sperm.simulation.
Simulation.checkpoint: the state and lag history, the step controller, the multirate
lag's evaluations, the works and, for a noisy run, the noise); the ``restore_*``
functions read such a dict back, each refusing with ValueError what does not fit the
run; ``noise_generator`` seeds the motors' noise stream or takes over its state. The
file format of the checkpoint is sperm.io.checkpoint's.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from typing import Any

import numpy as np

__all__ = ["CHECKPOINT_KEYS", "NOISE_STREAM", "checkpoint_of", "noise_generator",
           "restore_history", "restore_lag_next", "restore_lag_points", "restore_noise"]

#: the spawn key of the motors' noise stream (docs/model.md §8.8): SeedSequence(noise_seed,
#: spawn_key=(NOISE_STREAM,)) is independent of the initial perturbation's default_rng(seed)
NOISE_STREAM = 1
#: the entries every checkpoint holds (restore_history)
CHECKPOINT_KEYS = ("step", "time", "scheme", "state", "disturbance", "step_sizes",
                   "controller", "work")

#: lags_of(values, levels): a checkpoint's lagged quantities as the run uses them, or None
#: if they do not fit it (Simulation._lags_of)
LagsOf = Callable[[np.ndarray, int], "np.ndarray | None"]


def checkpoint_of(stepper, *, step: int, time: float, scheme: str, work: np.ndarray,
                  noise: tuple[int, Any, int] | None = None) -> dict[str, Any]:
    """Everything that continues the run exactly: step, time, scheme, state and lag history.

    ``state`` (k, 3 Nf + 3) holds the scheme's past states (oldest first;
    phi, n_plus, n_minus, x0 each, the head angle is phi(0)), ``disturbance``
    (k, Nf, 3) the lagged disturbance velocities u^d that go with them,
    ``step_sizes`` (k - 1) the steps between them, ``controller`` the step
    the adaptive controller tries next and its last error norm (docs/model.md
    §8.6), ``lag_ages`` (m,) and ``lag_values`` (m, Nf, 3) the last
    evaluations of u^d of the multirate lag (§8.7; newest first, ages back
    from the last record), ``lag_next`` the interval the adaptive lag waits
    for next (Eq. (8.5) of sperm.steppers), and ``work`` (W_a, W_d, P_a, P_d)
    the accumulated works with the powers of the last step. A noisy run (§8.8,
    ``noise`` = (noise_seed, its generator or None, the length of one increment))
    adds ``noise_increments`` (k, 3 Nf + 3), the Wiener increments of the last
    steps (Eq. (8.6) of sperm.steppers, oldest first), ``noise_seed`` and
    ``noise_state``, the generator's bit_generator.state as JSON.
    """
    st = stepper
    out = {
        "step": np.int64(step),
        "time": np.float64(time),
        "scheme": scheme,
        "state": np.stack([y for y, _ in st.history]),
        "disturbance": np.stack([lag for _, lag in st.history]),
        "step_sizes": np.array(st.step_sizes, dtype=np.float64),
        "controller": np.array([st.next_step, st.last_error]),
        "lag_ages": np.array([a for a, _ in st.lag_points], dtype=np.float64),
        "lag_values": np.stack([v for _, v in st.lag_points]),
        "lag_next": np.float64(st.lag_next),
        "work": work.copy(),
    }
    if noise is not None:
        noise_seed, rng, size = noise
        out["noise_increments"] = np.array(st.noise_history, dtype=np.float64).reshape(-1, size)
        out["noise_seed"] = np.int64(noise_seed)
        if rng is not None:
            out["noise_state"] = json.dumps(rng.bit_generator.state)
    return out


def restore_history(checkpoint: dict[str, Any], scheme: str, state_size: int, lags_of: LagsOf,
                    nf: int):
    """(history, step sizes, controller, step count, time) of a checkpoint_of dict, for a
    run of ``scheme`` whose states have ``state_size`` entries (Nf = ``nf``)."""
    for key in CHECKPOINT_KEYS:
        if key not in checkpoint:
            raise ValueError(f"checkpoint lacks {key!r}; it holds {sorted(checkpoint)}")
    if str(checkpoint["scheme"]) != scheme:
        raise ValueError(
            f"checkpoint was written by scheme {checkpoint['scheme']!r}, params.scheme is "
            f"{scheme!r}"
        )
    state = np.asarray(checkpoint["state"], dtype=np.float64)
    lag = np.asarray(checkpoint["disturbance"], dtype=np.float64)
    lags = lags_of(lag, state.shape[0]) if state.ndim == 2 else None
    if lags is None or state.shape[1] != state_size:
        raise ValueError(
            f"checkpoint state {state.shape} / disturbance {lag.shape} do not fit Nf = {nf}"
        )
    step = int(checkpoint["step"])
    n_sizes = state.shape[0] - 1
    sizes = np.asarray(checkpoint["step_sizes"], dtype=np.float64)
    if sizes.shape != (n_sizes,):
        raise ValueError(f"checkpoint step_sizes {sizes.shape} do not fit its {state.shape[0]} "
                         f"levels")
    controller = np.asarray(checkpoint["controller"], dtype=np.float64)
    if controller.shape != (2,):
        raise ValueError(f"checkpoint controller {controller.shape} must hold 2 values")
    history = list(zip(state, lags, strict=True))
    return history, list(sizes), [float(c) for c in controller], step, float(checkpoint["time"])


def restore_lag_points(checkpoint: dict[str, Any], lags_of: LagsOf, nf: int):
    """The multirate lag's evaluations of a checkpoint (§8.7), or None if it has none
    (a checkpoint without them: the newest level's u^d then counts as an evaluation
    of age 0)."""
    if "lag_ages" not in checkpoint or "lag_values" not in checkpoint:
        return None
    ages = np.asarray(checkpoint["lag_ages"], dtype=np.float64)
    values = np.asarray(checkpoint["lag_values"], dtype=np.float64)
    lags = lags_of(values, ages.size) if ages.ndim == 1 and ages.size else None
    if lags is None:
        raise ValueError(f"checkpoint lag_ages {ages.shape} / lag_values {values.shape} do "
                         f"not fit Nf = {nf}")
    return list(zip(ages, lags, strict=True))


def restore_lag_next(checkpoint: dict[str, Any]) -> float | None:
    """The adaptive lag's next interval of a checkpoint (Eq. (8.5)), or None if it has
    none (a checkpoint without it: the stepper's first interval)."""
    if "lag_next" not in checkpoint:
        return None
    lag_next = np.asarray(checkpoint["lag_next"], dtype=np.float64)
    if lag_next.shape != () or not (np.isfinite(lag_next) and lag_next >= 0.0):
        raise ValueError(f"checkpoint lag_next {lag_next!r} must be one finite number >= 0")
    return float(lag_next)


def _noise_entries(checkpoint: dict[str, Any] | None) -> dict[str, Any]:
    """The checkpoint if it holds noise increments, else an empty dict."""
    return checkpoint if checkpoint is not None and "noise_increments" in checkpoint else {}


def noise_generator(noise_seed: int, checkpoint: dict[str, Any] | None) -> np.random.Generator:
    """The motors' noise generator (Lambda > 0, docs/model.md §8.8): PCG64 on
    SeedSequence(noise_seed, spawn_key=(NOISE_STREAM,)), or, from a checkpoint of the
    same noise_seed, in the state it had there, so that a resumed noisy run draws what
    the uninterrupted one draws."""
    stored = _noise_entries(checkpoint)
    rng = np.random.Generator(np.random.PCG64(
        np.random.SeedSequence(noise_seed, spawn_key=(NOISE_STREAM,))))
    if "noise_state" in stored and int(stored["noise_seed"]) == noise_seed:
        rng.bit_generator.state = json.loads(stored["noise_state"])
    return rng


def restore_noise(checkpoint: dict[str, Any] | None, nf: int) -> list[np.ndarray]:
    """The Wiener increments of the last steps of a checkpoint (Eq. (8.6) of sperm.steppers),
    whenever it holds them (also into a noiseless continuation); empty without."""
    stored = _noise_entries(checkpoint)
    if not stored:
        return []
    increments = np.asarray(stored["noise_increments"], dtype=np.float64)
    if increments.ndim != 2 or increments.shape[1] != 3 * nf + 3:
        raise ValueError(f"checkpoint noise_increments {increments.shape} do not fit Nf = "
                         f"{nf}")
    return list(increments)
