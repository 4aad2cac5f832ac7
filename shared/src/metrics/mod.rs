//! Tracking statistics (the paper's Table 1) computed the same way by `sim` and `inspect`.
