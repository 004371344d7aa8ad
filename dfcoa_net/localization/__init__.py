"""Localisation core: Monte Carlo localisation (paper Algorithm 3; docs/design.md section 6 "MCL").

Pure (no I/O, no Zenoh). ``Mcl`` is the filter an agent steps; ``LikelihoodField`` is the
precomputed sensor model, built once per map and shareable between filters; ``motion`` and
``resampling`` hold the motion model, low-variance resampling and KLD-sampling; ``kernels`` their
compiled inner loops.
"""

from dfcoa_net.localization.likelihood_field import (
    LikelihoodField,
    LikelihoodWorkspace,
    scan_range_limits_m,
)
from dfcoa_net.localization.mcl import Mcl, MclEstimate, weighted_pose_stats
from dfcoa_net.localization.motion import (
    apply_odometry_increment,
    odometry_deltas,
    odometry_noise_std,
    sample_odometry_motion,
)
from dfcoa_net.localization.resampling import (
    KldSampler,
    kld_bin_keys,
    kld_bound,
    kld_sample_count,
    kld_z_quantile,
    low_variance_resample,
)

__all__ = [
    "KldSampler",
    "LikelihoodField",
    "LikelihoodWorkspace",
    "Mcl",
    "MclEstimate",
    "apply_odometry_increment",
    "kld_bin_keys",
    "kld_bound",
    "kld_sample_count",
    "kld_z_quantile",
    "low_variance_resample",
    "odometry_deltas",
    "odometry_noise_std",
    "sample_odometry_motion",
    "scan_range_limits_m",
    "weighted_pose_stats",
]
