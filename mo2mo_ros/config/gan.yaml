# Hyper-parameters of the non-expert -> expert motion translation GAN (1-D Pix2Pix).
# Loaded by mo2mo_ros.translators.gan.config.load_config; every key is required and unknown keys are an
# error, so this file is the single place these values live. A checkpoint stores a copy of the
# values it was trained with, and translation uses the checkpoint's copy, not this file.

# --- data -------------------------------------------------------------------------------------
sample_rate_hz: 100          # paper: 100 Hz; every motion is resampled to this before use
window: 256                  # n, samples per generator window (paper: 800 = 8 s at 100 Hz; on 12 s
                             # recordings 800 leaves few windows and trains ~7x slower per window)
train_window_step: 16        # d while cutting training windows (small d = more, overlapping windows;
                             # 32 halves the training time, x ratio 0.57 -> 0.68 in cross-validation)
translate_window_step: 32    # d while translating; the overlap n - d is cross-faded by Eq. (6)
dtw_window_s: null           # Sakoe-Chiba band for pairing/alignment [s]; null = unconstrained
                             # (same definition as evaluation: see mo2mo_ros/evaluation/dtw.py)
pairing: all                 # nearest: each non-expert trial is paired with the expert trial at the
                             # smallest x+y DTW distance (paper); all: with every expert trial, so
                             # G learns what the experts share, not one trial's quirks (2x windows)
trim_idle_s: 0.5             # training motions keep this much rest before the first / after the last
                             # movement (a recording that waited at rest would fill the training set
                             # with windows of a resting leader); null = as recorded
time_warp: 0.15              # beyond the paper: every epoch, each training pair is replayed at a random
                             # pace (log pace = time_warp * N(0, 1) + a smooth wave of that std), so
                             # G does not key on a trial's pace; 0 = the recorded pace only (0.25:
                             # no better in cross-validation)
augment_rotation_deg: 0      # > 0: every epoch each training pair is also turned on the paper by a random
                             # angle within +-this (x-y and Fx-Fy together), so the model meets stroke
                             # directions the training characters lack; 0 = as recorded
augment_shift_m: 0.0         # > 0: every epoch each training pair is also moved on the paper by one random x-y
                             # offset (uniform within +-this [m], kept inside the dataset's position bounds),
                             # expert and non-expert together, so G cannot tell a stroke by where it lies: the
                             # recipe's G keys its lateral force on that (docs/translation.md); 0 = as recorded
timeline: input              # input: the translation keeps the input's clock (paper: sample i of the output is
                             # sample i of the input); expert: G also generates the expert's pace (the rate of
                             # the expert's clock along the DTW pairing path) and the output is replayed on
                             # that clock, so it drops the hesitations and lasts as long as an expert's
lateral_force: generated     # generated: Fx, Fy as G generates them; dynamics: from the output's own motion,
                             # F = m a + b v + mu |Fz| v/|v| fitted on the training experts (translators/gan/dynamics)
xy_source: generated         # generated: x, y as G generates them (paper); input: the input's x, y (after
                             # shape_correction) replace them, so the shape's skill is the learned shape map's:
                             # on characters G has not seen its own x-y correction is worse than none
                             # (docs/translation.md)
pace_smoothing_s: 0.0        # timeline expert: the generated pace is averaged over a Gaussian of this std [s]
                             # before the output is replayed on it (a pace that flickers makes the path jerk)
path_speed_smoothing_s: 0.0  # timeline expert: > 0 replays the x-y along the input's own path at the arc length
                             # the replay reached, averaged over a Gaussian of this std [s]: the path is kept, its
                             # speed smoothed (translate.along_path)
xy_smoothing_s: 0.02         # > 0: the output's x-y averaged over a Gaussian of this std [s] on its own clock, last
                             # (an expert's hand passes a corner it runs through round, not in a kink); 0 = the paper
stroke_features: none        # none: the generator sees the motion only (paper); phase: also, as input channels
                             # computed from the input alone (translators/gan/stroke_features), the contact and the
                             # phase within the stroke (0 at touchdown, 1 at the lift); phase_ending: and the
                             # ending the stroke is meant to have (tome / hane / harai, from its geometry)
alignment_axes: [x, y, z]    # position axes whose joint DTW path aligns the paired expert onto the
                             # non-expert (pairing itself is always on x, y as in the paper). [x, y]
                             # leaves touchdown / press-in / lift (x-y still) unaligned: the expert's
                             # force pulses there are averaged away in the target.
alignment_smoothing_s: 0.09  # > 0: the aligned expert is interpolated along the DTW path's index map
                             # averaged over this time, instead of repeating samples where the expert
                             # was faster (a staircase the generator imitates as jitter); 0 = steps

# --- normalisation ----------------------------------------------------------------------------
# 'input': each motion is scaled by its own per-channel min/max and the output is rescaled with
#          the input's min/max (paper 3.1: the task's extent comes from the input).
# 'dataset': one min/max over all training motions (both skills), stored in the checkpoint, so the
#          generator can produce amplitudes the input never reached (e.g. an expert's pressure).
position_scaling: dataset    # paper: input. 'dataset' lets G correct the proportions and the cut-short
                             # sweeps (input min/max would copy the non-expert's extent)
position_frame: absolute     # absolute: x, y as recorded (paper); window: each window's x, y relative to the
                             # input window's mean x-y, so G sees the local shape of a stroke, not where
                             # on the paper (or in the training character) it lies
shape_correction: none       # affine: before the generator, the input's x-y about its character's centre is
                             # mapped by a 2x2 matrix + offset fitted on the training pairs (a writer's
                             # proportions and slant, corrected for any character); none: the paper
force_frame: paper           # stroke: Fx, Fy as seen by the model are along and across the input's path
                             # (its smoothed x-y velocity's direction), turned back after generating:
                             # the force of a stroke reads the same in any direction; paper: x, y
dataset_range_margin: 0.1    # 'dataset' bounds widened by this fraction of the span on each side
dataset_range_quantile: 0.001  # 'dataset' bounds are these quantiles (0 = min/max): recorded force has
                             # rare spikes of hundreds of N that would crush the +-5 N of writing

# --- networks (junyanz/pytorch-CycleGAN-and-pix2pix defaults, converted to 1-D) ------------------
generator: unet              # unet (pix2pix unet: the whole window in view) | resnet (pix2pix resnet_6blocks,
                             # local view); networks.GENERATORS
ngf: 32                      # generator filters in the first level (pix2pix: 64)
ndf: 32                      # discriminator filters in the first layer (pix2pix: 64)
unet_levels: 5               # down-sampling levels; 256 = 2^5 * 8 (800 = 2^5 * 25) needs no padding
n_layers_d: 3                # PatchGAN conv layers with stride 2 (pix2pix "basic" D)
kernel_size: 4               # conv kernel (stride 2, padding 1 halves the length exactly)
norm: batch                  # batch | instance | none
leaky_slope: 0.2             # LeakyReLU slope in the encoder and D (0 = ReLU as the paper says)
dropout: 0.5                 # dropout probability: the generator's only noise source (Pix2Pix)
dropout_levels: 3            # innermost decoder levels that carry dropout
dropout_at_inference: false  # false: deterministic translation (eval mode), true: sample like pix2pix test
upsampling: linear           # decoder: linear (x2 linear interpolation + conv, no 2-sample ripple) |
                             # transpose (pix2pix ConvTranspose1d)
init_gain: 0.02              # weights ~ N(0, init_gain)
residual_generator: true     # beyond the paper: G outputs sigmoid(logit(input) + U-Net(input)),
                             # i.e. learns the correction and starts as the identity; true: every
                             # channel (force generated outright, 'position', invents a training
                             # character's lateral force on a new one: Fx 1.38 -> 1.26 of the
                             # non-expert's on unseen characters, and better on 永 too, in
                             # bench/bench_transfer.py); 'position': x, y, z only; false: paper
correction_smoothing_s: 0.05 # beyond the paper: > 0 low-passes the x, y, z correction of a residual generator over
                             # a Gaussian of this std [s] before it is added (networks.CorrectionFilter1d): the
                             # generator moves a stroke, it cannot wiggle it; 0 = as generated (the paper)

# --- optimisation -----------------------------------------------------------------------------
epochs: 40                   # epochs at the initial learning rate
epochs_decay: 20             # further epochs with the rate decayed linearly to zero (pix2pix 'linear')
batch_size: 16
lr: 0.0002                   # Adam, both networks
beta1: 0.5
beta2: 0.999
lambda_l1: 100.0             # L = L_BCE + lambda * L1 (paper Eq. 4: lambda = 100)
lambda_jerk: 0.0             # beyond the paper: + this * L1 of the 3rd time difference of x, y, z against the
                             # target's (the path's jerk); 0 = the paper
seed: 0                      # torch / numpy / python RNGs and the batch order
device: auto                 # auto (CUDA when present, else CPU) | cpu | cuda | cuda:N
keep_epoch_checkpoints: false  # true: also keep checkpoint_epoch_NNNN.safetensors every epoch

# --- force (beyond the paper) -------------------------------------------------------------------
# The paper's generated force was worse than the non-expert's (Table II: Fx 1.41, Fy 1.10,
# Fz 1.10 of the non-expert's DTW distance) because its discriminator ignored force.
# force_aware is the ablation switch: false reproduces the paper's setup (force scaled with the
# input's min/max, one L1 weight, one discriminator on all channels); true applies the three
# settings below.
force_aware: true
force_scaling: dataset       # pressure is part of the skill: let the model set its amplitude
lambda_l1_force: 400.0       # L1 weight of the force channels (position keeps lambda_l1)
split_discriminator: true    # separate PatchGAN heads judge position and force, so D cannot
                             # reach its optimum from position alone and G must get force right
