"""The arena experiment's measures over a set of passes (thesis §6.2, Eq. 6.2)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from driftlab.arena.passes import Passes


@dataclass(frozen=True)
class PassMetrics:
    """Measures of n passes (thesis §6.2, Table 6.3 onwards).

    Attributes:
        samples: n, the number of passes.
        mu_d_px: mean driven path length μ_d, px (NaN for n = 0).
        sigma_d_px: sample standard deviation σ_d (ddof = 1), px (NaN for n < 2).
        mu_t_s: mean pass duration μ_t, s (NaN for n = 0).
        mae_px: Eq. 6.2, ``(1/n) Σ |d_i − |m2 − m1|| − 2r``, reported as 0 when negative,
            px (NaN for n = 0).  The −2r allows for the pass running from the edge of one
            target region to the edge of the other.
    """

    samples: int
    mu_d_px: float
    sigma_d_px: float
    mu_t_s: float
    mae_px: float


def pass_metrics(passes: Passes) -> PassMetrics:
    """μ_d, σ_d, #samples, μ_t and the MAE of Eq. 6.2 for ``passes`` (thesis §6.2).

    The reference distance and r are the ones the passes were detected with.
    """
    return metrics_of(passes.d_px, passes.duration_s, passes.radius_px, passes.reference_distance_px)


def metrics_of(d_px: np.ndarray, duration_s: np.ndarray, radius_px: float,
               reference_distance_px: float) -> PassMetrics:
    """The measures of :func:`pass_metrics` from pass lengths and durations ``(n,)``."""
    d_px, duration_s = np.asarray(d_px, dtype=float), np.asarray(duration_s, dtype=float)
    n = len(d_px)
    if n == 0:
        nan = float("nan")
        return PassMetrics(samples=0, mu_d_px=nan, sigma_d_px=nan, mu_t_s=nan, mae_px=nan)
    mean_abs_error = np.mean(np.abs(d_px - reference_distance_px))
    return PassMetrics(
        samples=n,
        mu_d_px=float(np.mean(d_px)),
        sigma_d_px=float(np.std(d_px, ddof=1)) if n > 1 else np.nan,
        mu_t_s=float(np.mean(duration_s)),
        mae_px=float(max(mean_abs_error - 2 * radius_px, 0.0)),
    )
