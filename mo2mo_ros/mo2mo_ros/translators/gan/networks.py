"""Generator, discriminator and GAN loss of the 1-D Pix2Pix, after
junyanz/pytorch-CycleGAN-and-pix2pix models/networks.py with Conv2d -> Conv1d over time.

Tensors are (batch, channels, time); channels follow mo2mo_ros.core.names.AXES
(x, y, z, fx, fy, fz), each normalised to [0, 1], then with config.timeline 'expert' the pace
(PACE_CHANNEL, see dataset.pace_of); the generator's input (and D's condition) may carry
conditioning channels after those (config.stroke_features), which are not generated.
"""
from __future__ import annotations

import functools
import math

import torch
from torch import nn

from .stroke_features import feature_count

POSITION_CHANNELS = (0, 1, 2)
#: Inputs of a residual generator are clamped to [eps, 1 - eps] before the logit (|logit| < 6.9).
RESIDUAL_EPS = 1e-3
FORCE_CHANNELS = (3, 4, 5)
#: The expert's pace (config.timeline 'expert'): judged and weighed with the position, as the
#: path and the speed along it are one motion.
PACE_CHANNEL = 6


def channel_count(config) -> int:
    """The channels the generator generates (and D judges)."""
    return 7 if config.timeline == 'expert' else 6


def input_channel_count(config) -> int:
    """The generator's input channels: channel_count and the conditioning channels
    (config.stroke_features, stroke_features.FEATURE_CHANNELS)."""
    return channel_count(config) + feature_count(config.stroke_features)


def position_channels(config) -> tuple:
    """The channels of the position group (L1 weight lambda_l1, the position head of D)."""
    return POSITION_CHANNELS + ((PACE_CHANNEL,) if config.timeline == 'expert' else ())


def get_norm_layer(norm_type: str = 'batch'):
    """Normalisation layer factory, as pix2pix's get_norm_layer."""
    if norm_type == 'batch':
        return functools.partial(nn.BatchNorm1d, affine=True, track_running_stats=True)
    if norm_type == 'instance':
        return functools.partial(nn.InstanceNorm1d, affine=False, track_running_stats=False)
    if norm_type == 'none':
        return lambda channels: nn.Identity()
    raise ValueError(f'normalization layer [{norm_type}] is not found')


def _uses_bias(norm_layer) -> bool:
    # BatchNorm has its own affine shift, so a conv bias before it is redundant (pix2pix rule).
    func = norm_layer.func if isinstance(norm_layer, functools.partial) else norm_layer
    return func is not nn.BatchNorm1d


def init_weights(net: nn.Module, init_gain: float = 0.02) -> nn.Module:
    """pix2pix 'normal' init: conv weights ~ N(0, gain), BatchNorm weight ~ N(1, gain), bias 0."""
    def init_func(m):
        classname = m.__class__.__name__
        if hasattr(m, 'weight') and ('Conv' in classname or 'Linear' in classname):
            nn.init.normal_(m.weight.data, 0.0, init_gain)
            if getattr(m, 'bias', None) is not None:
                nn.init.constant_(m.bias.data, 0.0)
        elif 'BatchNorm1d' in classname:
            nn.init.normal_(m.weight.data, 1.0, init_gain)
            nn.init.constant_(m.bias.data, 0.0)
    net.apply(init_func)
    return net


class UnetSkipConnectionBlock1d(nn.Module):
    """One U-Net level: down-sample, submodule, up-sample, concatenated with its input.

        X -------------------identity--------------------
        |-- downsampling -- |submodule| -- upsampling --|
    """

    def __init__(self, outer_nc, inner_nc, input_nc=None, submodule=None, outermost=False,
                 innermost=False, norm_layer=nn.BatchNorm1d, use_dropout=False, dropout=0.5,
                 kernel_size=4, leaky_slope=0.2, output_activation=True, upsampling='transpose'):
        super().__init__()
        self.outermost = outermost
        use_bias = _uses_bias(norm_layer)
        if input_nc is None:
            input_nc = outer_nc
        # kernel 4, stride 2, padding 1 halves the length exactly; the transpose doubles it.
        downconv = nn.Conv1d(input_nc, inner_nc, kernel_size=kernel_size, stride=2, padding=1,
                             bias=use_bias)
        downrelu = nn.LeakyReLU(leaky_slope, True)
        downnorm = norm_layer(inner_nc)
        uprelu = nn.ReLU(True)
        upnorm = norm_layer(outer_nc)

        def up_conv(in_nc, bias=use_bias):
            if upsampling == 'linear':
                # resize-convolution: a transposed conv of stride 2 computes odd and even output
                # samples with different kernel taps, so unless training balances them it
                # leaves a 2-sample ripple (jitter) in the motion
                return nn.Sequential(nn.Upsample(scale_factor=2, mode='linear',
                                                 align_corners=False),
                                     nn.Conv1d(in_nc, outer_nc, kernel_size=3, padding=1,
                                               bias=bias))
            return nn.ConvTranspose1d(in_nc, outer_nc, kernel_size=kernel_size, stride=2,
                                      padding=1, bias=bias)

        if outermost:
            upconv = up_conv(inner_nc * 2, bias=True)
            down = [downconv]
            # Sigmoid, not pix2pix's Tanh: the motion channels are min/max normalised to [0, 1].
            # (A residual generator applies it itself, after adding the input.)
            up = [uprelu, upconv] + ([nn.Sigmoid()] if output_activation else [])
            model = down + [submodule] + up
        elif innermost:
            upconv = up_conv(inner_nc)
            down = [downrelu, downconv]
            up = [uprelu, upconv, upnorm]
            model = down + up
        else:
            upconv = up_conv(inner_nc * 2)
            down = [downrelu, downconv, downnorm]
            up = [uprelu, upconv, upnorm]
            model = down + [submodule] + up
        if use_dropout and not outermost:
            # Dropout is the generator's noise source (Pix2Pix has no z vector).
            model = model + [nn.Dropout(dropout)]
        self.model = nn.Sequential(*model)

    def forward(self, x):
        if self.outermost:
            return self.model(x)
        return torch.cat([x, self.model(x)], 1)


class UnetGenerator1d(nn.Module):
    """U-Net over time: num_downs halvings, channel multiplier capped at 8, sigmoid output.

    Inputs whose length is not a multiple of 2**num_downs are padded (edge values repeated) and
    the output is cropped back, so any window length works.

    residual=True (beyond the paper): output = sigmoid(logit(input) + U-Net(input)). The U-Net
    then learns the *correction* from non-expert to expert; with weights near zero at
    initialisation the generator starts as the identity, so it starts as close to the expert as
    the non-expert is, instead of having to rebuild millimetre-accurate position from scratch.
    The first output_nc input channels are the ones corrected; any after them condition only
    (input_nc >= output_nc). residual may also be a tuple of channel indices: only those
    are residual (e.g. position, POSITION_CHANNELS), the others are a plain sigmoid output.
    """

    def __init__(self, input_nc=6, output_nc=6, num_downs=5, ngf=64, norm_layer=nn.BatchNorm1d,
                 dropout=0.5, dropout_levels=3, kernel_size=4, leaky_slope=0.2, residual=False,
                 upsampling='transpose', correction_filter: nn.Module | None = None):
        super().__init__()
        if num_downs < 2:
            raise ValueError('the U-Net needs at least 2 levels')
        if residual and input_nc < output_nc:
            raise ValueError('a residual generator needs at least as many input as output channels')
        self.num_downs = num_downs
        if residual is True:
            residual = tuple(range(output_nc))
        self.residual = tuple(residual) if residual else ()
        mask = torch.zeros(1, output_nc, 1, dtype=torch.bool)
        mask[:, list(self.residual)] = True
        self.register_buffer('residual_mask', mask, persistent=False)
        self.correction_filter = correction_filter or nn.Identity()

        def width(level):  # filters at the inner side of a level (0 = outermost)
            return ngf * min(2 ** level, 8)

        common = dict(norm_layer=norm_layer, dropout=dropout, kernel_size=kernel_size,
                      leaky_slope=leaky_slope, upsampling=upsampling)
        innermost = num_downs - 1
        block = UnetSkipConnectionBlock1d(width(innermost - 1), width(innermost), innermost=True,
                                          use_dropout=dropout_levels >= 1, **common)
        for level in range(innermost - 1, 0, -1):
            block = UnetSkipConnectionBlock1d(
                width(level - 1), width(level), submodule=block,
                use_dropout=innermost - level < dropout_levels, **common)
        self.model = UnetSkipConnectionBlock1d(output_nc, ngf, input_nc=input_nc, submodule=block,
                                               outermost=True,
                                               output_activation=not self.residual, **common)

    def forward(self, x):
        length = x.shape[-1]
        multiple = 2 ** self.num_downs
        pad = (-length) % multiple
        padded = nn.functional.pad(x, (0, pad), mode='replicate') if pad else x
        out = self.model(padded)[..., :length]
        return (residual_output(x[:, :out.shape[1]], self.correction_filter(out),
                                self.residual_mask)
                if self.residual else out)


def residual_output(x, out, mask):
    """sigmoid(logit(x) + out) on the residual channels (mask), sigmoid(out) on the others."""
    # clamp: inputs may sit slightly outside [0, 1] ('dataset' scaling at translation)
    skip = torch.logit(x.clamp(RESIDUAL_EPS, 1 - RESIDUAL_EPS))
    return torch.sigmoid(torch.where(mask, skip + out, out))


class CorrectionFilter1d(nn.Module):
    """A fixed Gaussian low-pass (std `sigma` samples, edges repeated) over time of the
    correction a residual generator adds on `channels`, the others passed as they are: the
    generator can then move a stroke, not wiggle it (config.correction_smoothing_s). No weights:
    its kernel is a non-persistent buffer, so checkpoints are the same with or without it."""

    def __init__(self, nc: int, channels, sigma: float):
        super().__init__()
        half = max(1, int(math.ceil(3 * sigma)))
        kernel = torch.exp(-0.5 * (torch.arange(-half, half + 1, dtype=torch.float32)
                                   / max(sigma, 1e-6)) ** 2)
        self.half = half
        self.register_buffer('kernel', (kernel / kernel.sum()).view(1, 1, -1), persistent=False)
        mask = torch.zeros(1, nc, 1, dtype=torch.bool)
        mask[:, list(channels)] = True
        self.register_buffer('mask', mask, persistent=False)

    def forward(self, out):
        batch, nc, length = out.shape
        padded = nn.functional.pad(out.reshape(batch * nc, 1, length), (self.half, self.half),
                                   mode='replicate')
        smooth = nn.functional.conv1d(padded, self.kernel).reshape(batch, nc, length)
        return torch.where(self.mask, smooth, out)


class ResnetGenerator1d(nn.Module):
    """pix2pix's ResnetGenerator (resnet_6blocks) over time: a 7-sample convolution, two
    stride-2 down-samplings, `blocks` residual blocks at a quarter of the length, two
    up-samplings (as config.upsampling) and a 7-sample convolution to the output. Its field of
    view is local (~100 samples), unlike the U-Net's whole window. Sigmoid output, or residual
    on the channels of `residual` as UnetGenerator1d."""

    def __init__(self, input_nc=6, output_nc=6, ngf=64, norm_layer=nn.BatchNorm1d, dropout=0.5,
                 blocks=6, residual=(), upsampling='transpose',
                 correction_filter: nn.Module | None = None):
        super().__init__()
        if residual and input_nc < output_nc:
            raise ValueError('a residual generator needs at least as many input as output channels')
        self.residual = tuple(range(output_nc)) if residual is True else tuple(residual or ())
        mask = torch.zeros(1, output_nc, 1, dtype=torch.bool)
        mask[:, list(self.residual)] = True
        self.register_buffer('residual_mask', mask, persistent=False)
        self.correction_filter = correction_filter or nn.Identity()
        bias = _uses_bias(norm_layer)
        layers = [nn.ReplicationPad1d(3), nn.Conv1d(input_nc, ngf, 7, bias=bias),
                  norm_layer(ngf), nn.ReLU(True)]
        for k in range(2):
            layers += [nn.Conv1d(ngf * 2 ** k, ngf * 2 ** (k + 1), 3, stride=2, padding=1,
                                 bias=bias), norm_layer(ngf * 2 ** (k + 1)), nn.ReLU(True)]
        layers += [ResnetBlock1d(ngf * 4, norm_layer, dropout, bias) for _ in range(blocks)]
        for k in (2, 1):
            inner, outer = ngf * 2 ** k, ngf * 2 ** (k - 1)
            up = (nn.Sequential(nn.Upsample(scale_factor=2, mode='linear', align_corners=False),
                                nn.Conv1d(inner, outer, 3, padding=1, bias=bias))
                  if upsampling == 'linear' else
                  nn.ConvTranspose1d(inner, outer, 4, stride=2, padding=1, bias=bias))
            layers += [up, norm_layer(outer), nn.ReLU(True)]
        layers += [nn.ReplicationPad1d(3), nn.Conv1d(ngf, output_nc, 7)]
        self.model = nn.Sequential(*layers)

    def forward(self, x):
        length = x.shape[-1]
        pad = (-length) % 4
        padded = nn.functional.pad(x, (0, pad), mode='replicate') if pad else x
        out = self.model(padded)[..., :length]
        return (residual_output(x[:, :out.shape[1]], self.correction_filter(out),
                                self.residual_mask)
                if self.residual else torch.sigmoid(out))


class ResnetBlock1d(nn.Module):
    """x + conv-norm-relu-(dropout)-conv-norm (x), replicate padding (pix2pix's ResnetBlock)."""

    def __init__(self, dim, norm_layer, dropout, bias):
        super().__init__()
        layers = [nn.ReplicationPad1d(1), nn.Conv1d(dim, dim, 3, bias=bias), norm_layer(dim),
                  nn.ReLU(True)]
        if dropout > 0:
            layers.append(nn.Dropout(dropout))
        layers += [nn.ReplicationPad1d(1), nn.Conv1d(dim, dim, 3, bias=bias), norm_layer(dim)]
        self.block = nn.Sequential(*layers)

    def forward(self, x):
        return x + self.block(x)


class NLayerDiscriminator1d(nn.Module):
    """PatchGAN over time: a logit per receptive field (70 samples for 3 layers of kernel 4)."""

    def __init__(self, input_nc, ndf=64, n_layers=3, norm_layer=nn.BatchNorm1d, kernel_size=4,
                 leaky_slope=0.2):
        super().__init__()
        use_bias = _uses_bias(norm_layer)
        kw, padw = kernel_size, 1
        sequence = [nn.Conv1d(input_nc, ndf, kernel_size=kw, stride=2, padding=padw),
                    nn.LeakyReLU(leaky_slope, True)]
        nf_mult = 1
        for n in range(1, n_layers):
            nf_mult_prev, nf_mult = nf_mult, min(2 ** n, 8)
            sequence += [nn.Conv1d(ndf * nf_mult_prev, ndf * nf_mult, kernel_size=kw, stride=2,
                                   padding=padw, bias=use_bias),
                         norm_layer(ndf * nf_mult), nn.LeakyReLU(leaky_slope, True)]
        nf_mult_prev, nf_mult = nf_mult, min(2 ** n_layers, 8)
        sequence += [nn.Conv1d(ndf * nf_mult_prev, ndf * nf_mult, kernel_size=kw, stride=1,
                               padding=padw, bias=use_bias),
                     norm_layer(ndf * nf_mult), nn.LeakyReLU(leaky_slope, True)]
        # Logits, no sigmoid: GANLoss uses BCEWithLogits for numerical stability.
        sequence += [nn.Conv1d(ndf * nf_mult, 1, kernel_size=kw, stride=1, padding=padw)]
        self.model = nn.Sequential(*sequence)

    def forward(self, x):
        return self.model(x)


class ConditionalDiscriminator1d(nn.Module):
    """Pix2Pix's conditional D: judges cat(non-expert, candidate) along channels.

    ``heads`` lists the candidate channels each PatchGAN head sees (every head also sees the
    whole non-expert condition). One head on all channels is the paper's D; separate position
    and force heads make force a verdict of its own, so it cannot be outvoted by position.
    """

    def __init__(self, condition_nc=6, heads=((0, 1, 2, 3, 4, 5),), **nlayer_kwargs):
        super().__init__()
        self.heads = tuple(tuple(int(c) for c in head) for head in heads)
        self.nets = nn.ModuleList(
            NLayerDiscriminator1d(condition_nc + len(head), **nlayer_kwargs) for head in self.heads)

    def forward(self, condition, candidate) -> list[torch.Tensor]:
        return [net(torch.cat([condition, candidate[:, list(head)]], 1))
                for net, head in zip(self.nets, self.heads)]


class GANLoss(nn.Module):
    """Vanilla GAN objective (BCE with logits) against a real/fake label tensor of the
    prediction's shape; a list of head predictions gives the mean of their losses."""

    def __init__(self, target_real_label=1.0, target_fake_label=0.0):
        super().__init__()
        self.register_buffer('real_label', torch.tensor(target_real_label))
        self.register_buffer('fake_label', torch.tensor(target_fake_label))
        self.loss = nn.BCEWithLogitsLoss()

    def get_target_tensor(self, prediction, target_is_real):
        target = self.real_label if target_is_real else self.fake_label
        return target.expand_as(prediction)

    def __call__(self, prediction, target_is_real):
        if isinstance(prediction, (list, tuple)):
            return sum(self(p, target_is_real) for p in prediction) / len(prediction)
        return self.loss(prediction, self.get_target_tensor(prediction, target_is_real))


def residual_channels(config) -> tuple:
    """Channels the generator learns as a correction of its input: config.residual_generator
    true = all (the pace too), 'position' = x, y, z and the pace (force is generated outright),
    false = none."""
    value, position = config.residual_generator, position_channels(config)
    if value == 'position':
        return position
    return position + FORCE_CHANNELS if value else ()


def correction_filter(config, nc: int) -> nn.Module | None:
    """The low-pass of the position correction (config.correction_smoothing_s), None at 0."""
    sigma = config.correction_smoothing_s * config.sample_rate_hz
    channels = [c for c in POSITION_CHANNELS if c in residual_channels(config)]
    return CorrectionFilter1d(nc, channels, sigma) if sigma > 0.5 and channels else None


def _unet(config, nc_in: int, nc: int) -> nn.Module:
    return UnetGenerator1d(nc_in, nc, config.unet_levels, config.ngf, get_norm_layer(config.norm),
                           config.dropout, config.dropout_levels, config.kernel_size,
                           config.leaky_slope, residual=residual_channels(config),
                           upsampling=config.upsampling,
                           correction_filter=correction_filter(config, nc))


def _resnet(config, nc_in: int, nc: int) -> nn.Module:
    return ResnetGenerator1d(nc_in, nc, config.ngf, get_norm_layer(config.norm), config.dropout,
                             residual=residual_channels(config), upsampling=config.upsampling,
                             correction_filter=correction_filter(config, nc))


#: Generators by name (config.generator), as pix2pix's define_G: one line to add one, a builder
#: (config, input channels, output channels) -> module mapping (batch, input channels, n) in
#: [0, 1] onto (batch, output channels, n).
GENERATORS = {'unet': _unet, 'resnet': _resnet}


def define_G(config) -> nn.Module:
    if config.generator not in GENERATORS:
        raise ValueError(f'unknown generator {config.generator!r}; known: {sorted(GENERATORS)}')
    return init_weights(GENERATORS[config.generator](config, input_channel_count(config),
                                                          channel_count(config)),
                        config.init_gain)


def define_D(config) -> ConditionalDiscriminator1d:
    position = position_channels(config)
    heads = (position, FORCE_CHANNELS) if config.effective_split_discriminator \
        else (position + FORCE_CHANNELS,)
    net = ConditionalDiscriminator1d(input_channel_count(config), heads, ndf=config.ndf, n_layers=config.n_layers_d,
                                     norm_layer=get_norm_layer(config.norm),
                                     kernel_size=config.kernel_size,
                                     leaky_slope=config.leaky_slope)
    return init_weights(net, config.init_gain)
