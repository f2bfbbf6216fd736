"""The fast separable filters give what torch's and torchvision's slow ones give, and G-Net's
batch norm folded at inference gives what it gives unfolded."""

import pytest
import torch
import torch.nn.functional as F
import torchvision.transforms.functional as TF

from cgtl_lr.policies.cgtl.grasp_fcn import conv
from cgtl_lr.policies.image_filters import gaussian_blur2d, max_filter2d


@pytest.mark.parametrize("size", [(9, 5), (7, 7), (1, 3), (5, 1), (3, 11), (15, 13)])
def test_max_filter_is_max_pool(size):
    x = torch.randn(3, 2, 23, 31)
    expected = F.max_pool2d(x, size, stride=1, padding=(size[0] // 2, size[1] // 2))
    assert torch.equal(max_filter2d(x, size), expected)


def test_max_filter_rejects_even_windows():
    with pytest.raises(ValueError, match="odd"):
        max_filter2d(torch.zeros(1, 1, 8, 8), (4, 3))


@pytest.mark.parametrize("sigma", [1.0, 2.0, 3.5])
def test_gaussian_blur_is_torchvisions(sigma):
    x = torch.rand(4, 40, 37)
    k = 2 * int(torch.ceil(torch.tensor(2 * sigma))) + 1
    expected = TF.gaussian_blur(x[:, None], kernel_size=k, sigma=sigma)[:, 0]
    assert torch.allclose(gaussian_blur2d(x, sigma), expected, atol=1e-6)


def test_folded_batch_norm_at_inference():
    torch.manual_seed(0)
    block = conv(4, 8, stride=2, dilation=1)
    block.train()
    for _ in range(3):  # running statistics away from their initial values
        block(torch.randn(6, 4, 20, 20) * 3 + 1)
    block.eval()
    x = torch.randn(2, 4, 20, 20)
    with torch.no_grad():
        folded = block(x)
        plain = block[2](block[1](block[0](x)))
    assert torch.allclose(folded, plain, atol=1e-5)
    # where a gradient may be wanted the layers run unfolded, and the gradient reaches them
    block(x).sum().backward()
    assert block[0].weight.grad is not None and block[0].weight.grad.abs().sum() > 0


def test_folded_weights_follow_every_change_of_the_weights_and_statistics():
    """The folded weights are cached: an optimiser step (in place) or new running statistics
    must fold again, or inference would use stale weights."""
    torch.manual_seed(0)
    block = conv(4, 8).eval()
    x = torch.randn(2, 4, 12, 12)

    def plain():
        return block[2](block[1](block[0](x)))

    with torch.inference_mode():
        block(x)
    for change in (lambda: block[0].weight.add_(0.1), lambda: block[1].running_var.mul_(2.0),
                   lambda: block[1].bias.sub_(0.3)):
        with torch.no_grad():
            change()
        with torch.inference_mode():
            assert torch.allclose(block(x), plain(), atol=1e-5)
