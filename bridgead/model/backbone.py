"""Image encoder: a ResNet (torchvision's parameter names, so its state dicts load) and an FPN.

images (B*Cam, 3, H, W) -> FPN features, one (B*Cam, C, H/s, W/s) per level s in the
configured strides (stage i of the ResNet has stride 4 * 2**i).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from bridgead.model.config import BridgeADConfig

# ImageNet statistics, the normalisation every torchvision ResNet checkpoint expects.
IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


def _conv_bn(cin: int, cout: int, k: int, stride: int) -> tuple[nn.Conv2d, nn.BatchNorm2d]:
    return nn.Conv2d(cin, cout, k, stride, k // 2, bias=False), nn.BatchNorm2d(cout)


class BasicBlock(nn.Module):
    expansion = 1

    def __init__(self, cin: int, width: int, stride: int) -> None:
        super().__init__()
        self.conv1, self.bn1 = _conv_bn(cin, width, 3, stride)
        self.conv2, self.bn2 = _conv_bn(width, width, 3, 1)
        self.relu = nn.ReLU(inplace=True)
        self.downsample = None
        if stride != 1 or cin != width:
            self.downsample = nn.Sequential(*_conv_bn(cin, width, 1, stride))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        identity = x if self.downsample is None else self.downsample(x)
        out = self.relu(self.bn1(self.conv1(x)))
        out = self.bn2(self.conv2(out))
        return self.relu(out + identity)


class Bottleneck(nn.Module):
    expansion = 4

    def __init__(self, cin: int, width: int, stride: int) -> None:
        super().__init__()
        cout = width * self.expansion
        self.conv1, self.bn1 = _conv_bn(cin, width, 1, 1)
        self.conv2, self.bn2 = _conv_bn(width, width, 3, stride)   # stride on the 3x3 (ResNet v1.5)
        self.conv3, self.bn3 = _conv_bn(width, cout, 1, 1)
        self.relu = nn.ReLU(inplace=True)
        self.downsample = None
        if stride != 1 or cin != cout:
            self.downsample = nn.Sequential(*_conv_bn(cin, cout, 1, stride))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        identity = x if self.downsample is None else self.downsample(x)
        out = self.relu(self.bn1(self.conv1(x)))
        out = self.relu(self.bn2(self.conv2(out)))
        out = self.bn3(self.conv3(out))
        return self.relu(out + identity)


class StemMaxPool(nn.Module):
    """nn.MaxPool2d(3, 2, 1), the ResNet stem's pool. Without autograd it runs as two
    passes of three-way maxima over strided views (rows, then columns), which give the same
    values (a max is exact; -inf padding as the pool's), several times faster on CPU than
    PyTorch's eager pool, which also computes the argmax indices (docs/campaigns.md,
    Performance). With autograd on it is the pool itself: its gradient goes to one
    element of a tie, a maximum's would be split."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:         # (N, C, H, W) -> (N, C, Ho, Wo)
        if torch.is_grad_enabled():
            return F.max_pool2d(x, 3, 2, 1)
        h_out, w_out = (x.shape[-2] - 1) // 2 + 1, (x.shape[-1] - 1) // 2 + 1
        p = F.pad(x, (1, 1, 1, 1), value=float("-inf"))            # (N, C, H + 2, W + 2)
        cols = torch.maximum(torch.maximum(p[..., 0:2 * w_out:2], p[..., 1:2 * w_out + 1:2]),
                             p[..., 2:2 * w_out + 2:2])              # (N, C, H + 2, Wo)
        return torch.maximum(torch.maximum(cols[..., 0:2 * h_out:2, :], cols[..., 1:2 * h_out + 1:2, :]),
                             cols[..., 2:2 * h_out + 2:2, :])


class ResNet(nn.Module):
    """ResNet without the classifier; returns the four stage outputs (strides 4, 8, 16, 32)."""

    def __init__(self, block: str, layers: tuple[int, ...], widths: tuple[int, ...], stem_width: int) -> None:
        super().__init__()
        block_cls = Bottleneck if block == "bottleneck" else BasicBlock
        self.conv1 = nn.Conv2d(3, stem_width, 7, 2, 3, bias=False)
        self.bn1 = nn.BatchNorm2d(stem_width)
        self.relu = nn.ReLU(inplace=True)
        self.maxpool = StemMaxPool()
        cin = stem_width
        self.out_channels: list[int] = []
        for i, (n, w) in enumerate(zip(layers, widths, strict=True)):
            blocks = []
            for j in range(n):
                blocks.append(block_cls(cin, w, 2 if (j == 0 and i > 0) else 1))
                cin = w * block_cls.expansion
            setattr(self, f"layer{i + 1}", nn.Sequential(*blocks))
            self.out_channels.append(cin)

    def forward(self, x: torch.Tensor) -> list[torch.Tensor]:
        x = self.maxpool(self.relu(self.bn1(self.conv1(x))))
        outs = []
        for i in range(4):
            x = getattr(self, f"layer{i + 1}")(x)
            outs.append(x)
        return outs


class FPN(nn.Module):
    """Feature pyramid: 1x1 laterals, top-down nearest upsampling and sum, 3x3 outputs."""

    def __init__(self, in_channels: list[int], out_channels: int) -> None:
        super().__init__()
        self.lateral = nn.ModuleList(nn.Conv2d(c, out_channels, 1) for c in in_channels)
        self.output = nn.ModuleList(nn.Conv2d(out_channels, out_channels, 3, padding=1) for _ in in_channels)

    def forward(self, feats: list[torch.Tensor]) -> list[torch.Tensor]:
        lat = [conv(f) for conv, f in zip(self.lateral, feats, strict=True)]
        for i in range(len(lat) - 1, 0, -1):
            lat[i - 1] = lat[i - 1] + F.interpolate(lat[i], size=lat[i - 1].shape[-2:], mode="nearest")
        return [conv(x) for conv, x in zip(self.output, lat, strict=True)]


class ImageEncoder(nn.Module):
    """(B, Cam, 3, H, W) in [0, 1] -> list over levels of (B, Cam, C, H_l, W_l)."""

    def __init__(self, config: BridgeADConfig) -> None:
        super().__init__()
        self.levels = tuple(config.fpn_levels)
        self.backbone = ResNet(config.backbone_block, tuple(config.backbone_layers),
                               tuple(config.backbone_widths), config.stem_width)
        self.fpn = FPN([self.backbone.out_channels[i] for i in self.levels], config.embed_dims)
        self.register_buffer("mean", torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(IMAGENET_STD).view(1, 3, 1, 1), persistent=False)

    @property
    def strides(self) -> tuple[int, ...]:
        return tuple(4 * 2 ** i for i in self.levels)

    def forward(self, images: torch.Tensor) -> list[torch.Tensor]:
        b, cams = images.shape[:2]
        x = (images.flatten(0, 1) - self.mean) / self.std
        stages = self.backbone(x)
        feats = self.fpn([stages[i] for i in self.levels])
        return [f.view(b, cams, *f.shape[1:]) for f in feats]


def load_torchvision_resnet(backbone: ResNet, state_dict: dict[str, torch.Tensor]) -> None:
    """Load a torchvision-format ResNet state dict (its `fc.*` classifier is ignored).

    Raises ValueError listing missing, unexpected or wrongly shaped parameters.
    """
    state = {k.removeprefix("module."): v for k, v in state_dict.items()
             if not k.startswith(("fc.", "module.fc."))}
    own = backbone.state_dict()
    missing = sorted(set(own) - set(state))
    unexpected = sorted(set(state) - set(own))
    wrong = sorted(k for k in set(own) & set(state) if own[k].shape != state[k].shape)
    if missing or unexpected or wrong:
        raise ValueError(
            "ResNet state dict does not match the configured backbone: "
            f"missing {missing[:5]}{'...' if len(missing) > 5 else ''}, "
            f"unexpected {unexpected[:5]}{'...' if len(unexpected) > 5 else ''}, "
            f"wrong shape {[(k, tuple(state[k].shape), tuple(own[k].shape)) for k in wrong[:5]]}")
    backbone.load_state_dict(state)
