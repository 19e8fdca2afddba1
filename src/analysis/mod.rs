//! Measurement statistics: the pressure filter, time averages, confidence intervals, GUM budgets.
