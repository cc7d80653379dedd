"""Diverse stochastic forecasting (thesis chapters 8 and 9, issue 13): forecast-set metrics (APD, ADE, FDE,
MMADE, MMFDE, ASD, FSD), the synthetic crossroad data of §8.5.1 and the DPP pieces of the DSF sampler."""

from physpose.forecasting.metrics import ForecastError

__all__ = ["ForecastError"]
