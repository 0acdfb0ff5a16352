"""Pix2Pix1d: one training step of the conditional GAN, after pix2pix's models/pix2pix_model.py.

A = non-expert windows (the condition), B = DTW-aligned expert windows (the target); both
(batch, 6, n) in [0, 1]. D is stepped first on 0.5 * (real + fake), then G with D frozen on
L_BCE + lambda * L1 (paper Eq. 4), the L1 split by domain so force can weigh more than position,
plus lambda_jerk * the L1 of the third time difference of the position (beyond the paper: the
generated path's jerk held to the target's).
"""
from __future__ import annotations

import torch

from . import networks
from .config import GanConfig

#: Keys of the per-step losses (unweighted L1 values, so runs with different lambdas compare).
LOSS_NAMES = ('D_real', 'D_fake', 'G_GAN', 'G_L1', 'G_L1_position', 'G_L1_force', 'G_jerk')


class Pix2Pix1d:
    def __init__(self, config: GanConfig, device: str | torch.device = 'cpu'):
        self.config = config
        self.device = torch.device(device)
        self.netG = networks.define_G(config).to(self.device)
        self.netD = networks.define_D(config).to(self.device)
        self.criterionGAN = networks.GANLoss().to(self.device)
        betas = (config.beta1, config.beta2)
        self.optimizer_G = torch.optim.Adam(self.netG.parameters(), lr=config.lr, betas=betas)
        self.optimizer_D = torch.optim.Adam(self.netD.parameters(), lr=config.lr, betas=betas)
        self.optimizers = [self.optimizer_G, self.optimizer_D]
        # pix2pix 'linear' policy: constant for `epochs`, then linearly to 0 over `epochs_decay`.
        self.schedulers = [torch.optim.lr_scheduler.LambdaLR(o, self._lr_factor)
                           for o in self.optimizers]
        position = torch.tensor(networks.position_channels(config))
        force = torch.tensor(networks.FORCE_CHANNELS)
        self._position, self._force = position.to(self.device), force.to(self.device)
        self.losses = {name: 0.0 for name in LOSS_NAMES}

    def _lr_factor(self, epoch: int) -> float:
        return 1.0 - max(0, epoch + 1 - self.config.epochs) / float(self.config.epochs_decay + 1)

    # --- pix2pix interface ------------------------------------------------------------------
    def set_input(self, batch: dict):
        self.real_A = batch['A'].to(self.device, torch.float32)
        self.real_B = batch['B'].to(self.device, torch.float32)

    def forward(self):
        self.fake_B = self.netG(self.real_A)

    def backward_D(self):
        # fake_B detached: D's step must not push gradients into G.
        pred_fake = self.netD(self.real_A, self.fake_B.detach())
        self.loss_D_fake = self.criterionGAN(pred_fake, False)
        pred_real = self.netD(self.real_A, self.real_B)
        self.loss_D_real = self.criterionGAN(pred_real, True)
        self.loss_D = (self.loss_D_fake + self.loss_D_real) * 0.5
        self.loss_D.backward()

    def backward_G(self):
        pred_fake = self.netD(self.real_A, self.fake_B)
        self.loss_G_GAN = self.criterionGAN(pred_fake, True)
        error = torch.abs(self.fake_B - self.real_B)
        self.loss_G_L1_position = error.index_select(1, self._position).mean()
        self.loss_G_L1_force = error.index_select(1, self._force).mean()
        self.loss_G_jerk = torch.abs(third_difference(self.fake_B[:, :3])
                                     - third_difference(self.real_B[:, :3])).mean()
        self.loss_G = (self.loss_G_GAN
                       + self.config.lambda_l1 * self.loss_G_L1_position
                       + self.config.effective_lambda_l1_force * self.loss_G_L1_force
                       + self.config.lambda_jerk * self.loss_G_jerk)
        self.loss_G.backward()

    def optimize_parameters(self) -> dict:
        self.netG.train()
        self.netD.train()
        self.forward()
        self.set_requires_grad(self.netD, True)
        self.optimizer_D.zero_grad()
        self.backward_D()
        self.optimizer_D.step()
        # D frozen while G learns: G's loss must not change D's weights.
        self.set_requires_grad(self.netD, False)
        self.optimizer_G.zero_grad()
        self.backward_G()
        self.optimizer_G.step()
        self.losses = {
            'D_real': self.loss_D_real.item(), 'D_fake': self.loss_D_fake.item(),
            'G_GAN': self.loss_G_GAN.item(),
            'G_L1': torch.abs(self.fake_B.detach() - self.real_B).mean().item(),
            'G_L1_position': self.loss_G_L1_position.item(),
            'G_L1_force': self.loss_G_L1_force.item(), 'G_jerk': self.loss_G_jerk.item()}
        return self.losses

    def update_learning_rate(self):
        for scheduler in self.schedulers:
            scheduler.step()

    @staticmethod
    def set_requires_grad(nets, requires_grad=False):
        for net in nets if isinstance(nets, (list, tuple)) else [nets]:
            for param in net.parameters():
                param.requires_grad = requires_grad

    # --- inference --------------------------------------------------------------------------
    def generator_for_inference(self) -> torch.nn.Module:
        """G in eval mode, or with only its dropout active when dropout_at_inference is set."""
        return prepare_generator_for_inference(self.netG, self.config)


def third_difference(x: torch.Tensor) -> torch.Tensor:
    """(batch, C, n) -> (batch, C, n - 3): x[k+3] - 3 x[k+2] + 3 x[k+1] - x[k], the jerk times
    the sample time cubed."""
    return x[..., 3:] - 3 * x[..., 2:-1] + 3 * x[..., 1:-2] - x[..., :-3]


def prepare_generator_for_inference(netG: torch.nn.Module, config: GanConfig) -> torch.nn.Module:
    netG.eval()
    if config.dropout_at_inference:
        for module in netG.modules():
            if isinstance(module, torch.nn.Dropout):
                module.train()
    return netG
