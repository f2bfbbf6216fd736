"""CGTL and the methods of the paper's comparisons: configs, networks, policies."""

from cgtl_lr.policies.cgtl.configuration_cgtl import METHOD_CONFIGS, CGTLConfig
from cgtl_lr.policies.cgtl.grasp_fcn import RotatedGraspNet
from cgtl_lr.policies.cgtl.modeling_cgtl import POLICY_CLASSES, CGTLPolicy
from cgtl_lr.policies.cgtl.networks import GNet, MTCNet

__all__ = ["METHOD_CONFIGS", "POLICY_CLASSES", "CGTLConfig", "CGTLPolicy", "GNet", "MTCNet", "RotatedGraspNet"]
