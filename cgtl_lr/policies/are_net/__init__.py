"""ARE-Net: the air resistance estimation network of the paper (Fig. 1, Section II-C)."""

from cgtl_lr.policies.are_net.configuration_are_net import AreNetConfig
from cgtl_lr.policies.are_net.modeling_are_net import AreNetPolicy, masked_smooth_l1

__all__ = ["AreNetConfig", "AreNetPolicy", "masked_smooth_l1"]
