"""1-D Pix2Pix translating non-expert motions into expert ones (paper sections 2-3), ROS-free.

Modules: config (hyper-parameters from config/gan.yaml), networks (U-Net G, PatchGAN D),
model (Pix2Pix1d training step), dataset (DTW-paired windows), trainer (training loop),
checkpoint (safetensors save/load), translate (Motion in, translated Motion out).
"""
