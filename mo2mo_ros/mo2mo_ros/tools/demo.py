"""demo: the main job, from nothing to the paper's result, on the node graph.

    demo [--output-dir output/demo] [--character ei] [--expert-trials 3] [--non-expert-trials 6]
         [--epochs N --epochs-decay M] [--redo record train translate replay report]

1. bring up the graph as `ros2 run` starts it: the robot loop (leader and follower sim_robot,
   bilateral_controller, operator) composed in one robot_loop process, or one process
   each with --separate-processes; recorder and translator (parameters from config/); wait
   for the controller's ~/status to say ready;
2. record demonstrations in bilateral mode, one labelled bag per trial (the paper's protocol:
   expert 3, non-expert 6 trials of one character; the last of each is held out);
3. train the translator (the `train` command, progress bar): the paper's GAN, and beside it the
   expert hand (translators.expert_hand, `train --translator expert_hand`: seconds) on the same
   split;
4. translate the held-out non-expert bag with a call to the translator's ~/translate service;
5. replay the translation with the controller's ~/replay action, recording the follower;
6. the unseen character (--unseen): one trial each and the non-expert's counterparts, its
   non-expert trial translated by both translators and replayed with --unseen-translator's
   (the expert hand's by default);
7. evaluate and report: Table II (the paper's setup: the GAN), waveform and x-y figures, the
   calligraphy, the unseen character's tables (both translators) and skill card, report.md.

Each step is skipped when its result exists (resumable); --redo STEP forces it again.
"""
from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
import shutil
import subprocess
import sys
import time

import numpy as np

from mo2mo_msgs.action import Replay
from mo2mo_msgs.srv import StartRecording, Translate
from mo2mo_ros.client.console import (COUNTERPART, GoalInterrupted, GraphClient,  # noqa: F401
                                      Progress, Trial, console, counterparts, finish_recording,
                                      interrupts_held, protocol, record_trials)
from mo2mo_ros.client.graph import CONFIG_DIR, Graph
from mo2mo_ros.client.watch import LoopStalled
from mo2mo_ros.bags import BagError, bag_cut_short, bag_is_complete, read_labels, read_motion
from mo2mo_ros.core.motion import Motion
from mo2mo_ros.core.names import (AXES, AXIS_LABELS, EXPERT, FOLLOWER_MOTION, FOLLOWER_STATE,
                                   NON_EXPERT, VIRTUAL_LEADER_MOTION, profile_key)
from mo2mo_ros.tools.scoring import EXPERT_HAND, GENERATED
from mo2mo_ros.translators import DEFAULT_TRANSLATOR

STEPS = ('record', 'train', 'translate', 'replay', 'unseen', 'report')


def log(message: str) -> None:
    print(f'[demo {time.strftime("%H:%M:%S")}] {message}', flush=True)


def train_model(out: Path, trials: list[Trial], epochs: int | None, epochs_decay: int | None,
                gan_config: str | None, redo: bool) -> tuple[Path, bool]:
    """(checkpoint, whether it was trained now), trained on the protocol's `trials` only: the
    bags folder also holds the unseen character's trials, which must stay unseen."""
    gan_dir = out / 'gan'
    checkpoint = gan_dir / 'checkpoint_last.safetensors'
    done_marker = gan_dir / 'trained.json'
    command = [sys.executable, '-m', 'mo2mo_ros.tools.train', '--translator', 'gan',
               '--bags', *(str(out / 'bags' / t.bag_name) for t in trials),
               '--output-dir', str(gan_dir), '--holdout', '1']
    if gan_config:
        command += ['--config', gan_config]
    if epochs is not None:
        command += ['--epochs', str(epochs)]
    if epochs_decay is not None:
        command += ['--epochs-decay', str(epochs_decay)]
    # what the model is trained from: the command and the GAN configuration's text
    config_text = Path(gan_config or CONFIG_DIR / 'gan.yaml').read_text()
    recipe = {'command': command[1:], 'config': config_text}
    started_marker = gan_dir / 'started.json'
    same_recipe = (started_marker.exists()
                   and json.loads(started_marker.read_text()) == recipe)
    if done_marker.exists() and checkpoint.exists() and same_recipe and not redo:
        log(f'train: model exists ({checkpoint}), kept')
        return checkpoint, False
    if gan_dir.exists() and (redo or not same_recipe or done_marker.exists()):
        if not same_recipe and not redo:
            log('train: the GAN configuration or options changed: training anew')
        shutil.rmtree(gan_dir)
    gan_dir.mkdir(parents=True, exist_ok=True)
    if checkpoint.exists():
        command += ['--resume']  # an interrupted training of the same recipe goes on
    else:
        started_marker.write_text(json.dumps(recipe, indent=1))
    log('train: ' + ' '.join(command[1:]))
    subprocess.run(command, check=True)
    done_marker.write_text(json.dumps(recipe, indent=1))
    return checkpoint, True


def fit_expert_hand(out: Path, trials: list[Trial], redo: bool) -> Path | None:
    """The expert hand (`train --translator expert_hand`) fitted on the protocol's `trials` with
    the GAN's split, saved under out/expert_hand/; None (said) where it cannot be fitted (no
    training pair with as many strokes): its rows are left out then."""
    folder = out / 'expert_hand'
    model = folder / 'expert_hand.json'
    if model.exists() and not redo:
        log(f'train: expert hand exists ({model}), kept')
        return model
    if folder.exists():
        shutil.rmtree(folder)
    command = [sys.executable, '-m', 'mo2mo_ros.tools.train', '--translator', 'expert_hand',
               '--bags', *(str(out / 'bags' / t.bag_name) for t in trials),
               '--output-dir', str(folder), '--holdout', '1']
    done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode != 0:
        why = (done.stderr.strip().splitlines() or ['no message'])[-1]
        log(f'train: expert hand not fitted ({why}); its rows are left out')
        return None
    log(f'train: {done.stdout.strip().splitlines()[-1]}')
    return model


def translate_heldout(client: GraphClient, out: Path, heldout: Trial, model: Path,
                      redo: bool, prefix: str = 'generated') -> Path:
    output = out / 'translations' / f'{prefix}_{heldout.character}'
    if output.exists() and bag_is_complete(output) and not redo:
        log(f'translate: {output} exists, kept')
        return output
    if output.exists():
        shutil.rmtree(output)
    request = Translate.Request(input_bag=str(out / 'bags' / heldout.bag_name),
                                output_bag=output.name, model=str(model))
    answer = client.call(client.translate_client, request, timeout=300)
    if not answer.success:
        raise RuntimeError(f'translation failed: {answer.message}')
    log(f'translate: {answer.message}')
    return Path(answer.output_bag)


def replay_translation(client: GraphClient, out: Path, generated: Path, redo: bool,
                       result_file: str = 'replay_result.json') -> Path:
    name = 'replay_' + generated.name
    path = out / 'bags' / name
    # kept only whole: a replay that did not end (Ctrl-C, a failure) left a bag cut short
    if path.exists() and bag_is_complete(path, FOLLOWER_MOTION) and (out / result_file).exists() \
            and not redo:
        log(f'replay: {path} exists, kept')
        return path
    if path.exists():
        why = bag_cut_short(path) or ('--redo' if redo else f'no {result_file}'
                                      if bag_is_complete(path, FOLLOWER_MOTION)
                                      else 'not closed by its recorder')
        log(f'replay: {path}: {why}: replaying again')
        shutil.rmtree(path)
    with interrupts_held() as pending:   # a recording started is a recording owned
        started = client.call(client.start_recording, StartRecording.Request(
            bag_name=name, skill='generated', task=read_labels(generated).get('task', ''),
            trial=-1))
    if not started.success:
        raise RuntimeError(f'recorder refused {name}: {started.message}')
    if pending:
        finish_recording(client, False)
        raise KeyboardInterrupt(pending[0])
    progress = Progress('replay')
    whole = False
    try:
        result = client.run_action(client.replay, Replay.Goal(trajectory_bag=str(generated)),
                                   timeout=900, on_feedback=progress, what='replay',
                                   say=progress.clearing(log))
        whole = result.success
    except GoalInterrupted as interrupted:
        whole = interrupted.whole
        raise
    finally:
        progress.close()
        finish_recording(client, whole)
    if not result.success:
        raise RuntimeError(f'replay failed: {result.message}')
    log(f'replay: {result.message}')
    (out / result_file).write_text(json.dumps({
        'rms_position_error_m': list(result.rms_position_error),
        'rms_force_error_n': list(result.rms_force_error), 'duration_s': result.duration},
        indent=1))
    return path


#: the translations of the unseen character, by label: (translation bag prefix, --unseen-translator)
UNSEEN_TRANSLATORS = {GENERATED: ('generated', 'gan'), EXPERT_HAND: ('expert_hand', 'expert_hand')}
assert DEFAULT_TRANSLATOR in [name for _, name in UNSEEN_TRANSLATORS.values()], \
    'the demo has no unseen translation for the default translator (translators.DEFAULT_TRANSLATOR)'


def unseen_character(client: GraphClient, out: Path, name: str, models: dict, replayed: str,
                     redo: bool) -> dict:
    """Task from the input, skill from the model: a character the model never saw (config/
    evaluation.yaml's seeds), written once by each skill, the non-expert's translated by each of
    `models` ({label: translator file}, UNSEEN_TRANSLATORS' labels) and replayed by the follower
    with `replayed`'s, and the non-expert trial's counterparts (the expert writing its task,
    counterpart_seeds) for the paired reference. Returns the trials and bags for the report."""
    from mo2mo_ros.characters import find_character
    from mo2mo_ros.tools.characters import key
    from mo2mo_ros.tools.scoring import load_evaluation_config
    evaluation = load_evaluation_config()
    seeds = evaluation['evaluation_seeds']
    character = key(find_character(name))
    expert = Trial(EXPERT, 1, character, seed=seeds[profile_key(EXPERT)][0])
    non_expert = Trial(NON_EXPERT, 1, character, seed=seeds[profile_key(NON_EXPERT)][0])
    paired = counterparts(non_expert, evaluation['counterpart_seeds'][:2])
    if record_trials(client, [expert, non_expert], out / 'bags', redo):
        redo = True
    record_trials(client, paired, out / 'bags', redo)   # they change no translation
    translations = {label: translate_heldout(client, out, non_expert, model, redo,
                                             prefix=UNSEEN_TRANSLATORS[label][0])
                    for label, model in models.items()}
    replay = replay_translation(client, out, translations[replayed], redo,
                                result_file=f'replay_result_{character}.json')
    return {'character': character, 'glyph': find_character(name).glyph, 'expert': expert,
            'non-expert': non_expert, 'translations': translations, 'replayed': replayed,
            'replay': replay, 'counterparts': paired}


def pressing_force(motion: Motion) -> Motion:
    """A leader motion with its force as the operator's push on the paper side (-f_leader).

    The leader's external force is the hand pushing down (negative z); under bilateral control it
    balances the paper's reaction on the follower, which is what the paper plots (Fz > 0 when
    the brush presses)."""
    return Motion(motion.t, motion.position, -motion.force, dict(motion.labels))


def write_report(out: Path, trials: list[Trial], generated: Path, replay_bag: Path,
                 model: Path, argv: list[str], unseen: dict | None = None) -> Path:
    from mo2mo_ros.translators.gan.checkpoint import file_sha256
    from mo2mo_ros.core.plots import plot_waveforms, plot_xy_trajectories
    from mo2mo_ros.tools.scoring import dtw_table, format_table

    figures = out / 'figures'
    figures.mkdir(parents=True, exist_ok=True)
    bags = out / 'bags'
    expert = next(t for t in reversed(trials) if t.skill == EXPERT)
    non_expert = next(t for t in reversed(trials) if t.skill == NON_EXPERT)
    leader = {'non-expert': read_motion(bags / non_expert.bag_name),
              'expert': read_motion(bags / expert.bag_name),
              GENERATED: read_motion(generated)}
    # The robot's replay: the follower during the replayed trajectory (ease-in/out cut off),
    # compared with what the follower did while the expert wrote: follower against follower,
    # since a leader's force also carries the hand's push on both robots' masses.
    virtual = read_motion(replay_bag, VIRTUAL_LEADER_MOTION)
    replayed = read_motion(replay_bag, FOLLOWER_MOTION)
    offset = (virtual.labels['start_stamp_ns'] - replayed.labels['start_stamp_ns']) * 1e-9
    inside = (replayed.t >= offset - 1e-9) & (replayed.t <= offset + virtual.duration + 1e-9)
    replay_motion = Motion(replayed.t[inside] - offset, replayed.position[inside],
                           replayed.force[inside])
    table = dtw_table(leader['expert'], {'non-expert': leader['non-expert'],
                                         GENERATED: leader[GENERATED]})
    replay_table = dtw_table(read_motion(bags / expert.bag_name, FOLLOWER_MOTION),
                             {'non-expert': read_motion(bags / non_expert.bag_name, FOLLOWER_MOTION),
                              'replay': replay_motion})
    table['distances']['replay (follower)'] = replay_table['distances']['replay']
    table['ratios']['replay (follower)'] = replay_table['ratios']['replay']
    table_text = format_table(table, title='Table II: DTW distance to the held-out expert')
    table_text += ('\n"replay (follower)": the follower replaying the translation, against the '
                   "follower's record of the expert demonstration; its ratio is to the "
                   "follower's record of the non-expert demonstration.")
    (out / 'dtw_table.json').write_text(json.dumps(table, indent=1))
    (out / 'dtw_table.txt').write_text(table_text + '\n')

    shown = {name: pressing_force(m) for name, m in leader.items()}
    plot_waveforms(shown, figures / 'waveforms.png', title='leader motion: ' + ', '.join(AXIS_LABELS[a] for a in AXES))
    plot_xy_trajectories(shown, figures / 'xy_trajectories.png',
                         title='x-y trajectory, red where Fz > 0.1 N')
    follower_paths = {'non-expert': read_motion(bags / non_expert.bag_name, FOLLOWER_STATE),
                      'expert': read_motion(bags / expert.bag_name, FOLLOWER_STATE),
                      'robot replay of the translation': read_motion(replay_bag, FOLLOWER_STATE)}
    ink = calligraphy_table(follower_paths, figures, 'calligraphy_')

    unseen_lines = []
    if unseen:
        unseen_lines = _unseen_section(out, unseen, figures, model)
    replay_result = json.loads((out / 'replay_result.json').read_text())
    lines = [
        '# mo2mo_ros demo report', '',
        f'Character `{trials[0].character}`; {sum(t.skill == EXPERT for t in trials)} expert and '
        f'{sum(t.skill == NON_EXPERT for t in trials)} non-expert trials recorded in bilateral '
        f'mode; held out: `{expert.bag_name}`, `{non_expert.bag_name}`.',
        f'Model: `{model}` (sha256 `{file_sha256(model)[:16]}`).', '',
        '## Table II: DTW distance to the held-out expert', '', '```', table_text, '```', '',
        'One held-out pair is a noisy judge: to hold out every trial in turn (3 folds, a '
        'training run each), `python bench/bench_gan.py --ablation --ablation-data '
        f'{bags} --ablation-repeats 3`.', '',
        f'Replay tracking (controller): rms position error '
        f'{np.round(np.array(replay_result["rms_position_error_m"]) * 1e3, 3).tolist()} mm, '
        f'rms force error {np.round(replay_result["rms_force_error_n"], 3).tolist()} N.', '',
        '## Calligraphy (follower brush, rendered from tip path and pressure)', '',
        *ink, '',
        *unseen_lines,
        '## Motion (paper Fig. 9) and x-y trajectories (Figs. 10-12)', '',
        '![waveforms](figures/waveforms.png)', '', '![xy](figures/xy_trajectories.png)', '',
        '![loss curves](gan/loss_curves.png)', '',
        '## Redo any step', '',
        '```',
        'bash scripts/demo.sh ' + ' '.join(argv) + ' --redo record      # re-record every trial',
        'bash scripts/demo.sh ' + ' '.join(argv) + ' --redo train       # retrain (then translate, replay)',
        'bash scripts/demo.sh ' + ' '.join(argv) + ' --redo translate replay report',
        f'python -m mo2mo_ros.tools.train --translator gan --bags {bags} --output-dir '
        f'{out / "gan"} --holdout 1',
        'python -m mo2mo_ros.tools.evaluate --help',
        '```', '']
    report = out / 'report.md'
    report.write_text('\n'.join(lines))
    return report


def calligraphy_table(paths: dict, figures: Path, prefix: str) -> list[str]:
    """Each named follower path rendered as ink to figures/<prefix><first word>.png, all on the
    expert's extent; the report's markdown table of them."""
    from mo2mo_ros.core.calligraphy import default_extent, render_calligraphy
    extent = default_extent(paths['expert'])
    files = {}
    for name, motion in paths.items():
        files[name] = f'{prefix}{name.split()[0].replace("-", "_")}.png'
        render_calligraphy(motion, figures / files[name], extent=extent)
    return [' | '.join(files), ' | '.join('---' for _ in files),
            ' | '.join(f'![{name}](figures/{file})' for name, file in files.items())]


def _unseen_section(out: Path, unseen: dict, figures: Path, model: Path) -> list[str]:
    """Report lines for the unseen character: its Table II, the paired reference, its
    calligraphy and its skill card."""
    from mo2mo_ros.tools.scoring import dtw_table, format_table
    bags = out / 'bags'
    character = unseen['character']

    def leader(path: Path) -> Motion:   # labelled with its bag's name (scoring, figure titles)
        motion = read_motion(path)
        motion.labels['bag'] = path.name
        return motion
    translations = {label: leader(Path(path)) for label, path in unseen['translations'].items()}
    motions = {'expert': leader(bags / unseen['expert'].bag_name),
               'non-expert': leader(bags / unseen['non-expert'].bag_name), **translations,
               'counterparts': [leader(bags / t.bag_name) for t in unseen.get('counterparts', [])]}
    table = dtw_table(motions['expert'], {'non-expert': motions['non-expert'], **translations})
    (out / f'dtw_table_{character}.json').write_text(json.dumps(table, indent=1))
    paired_lines = _paired_unseen(out, character, motions, list(translations), model)
    paths = {'non-expert': read_motion(bags / unseen['non-expert'].bag_name, FOLLOWER_STATE),
             'expert': read_motion(bags / unseen['expert'].bag_name, FOLLOWER_STATE),
             'robot': read_motion(unseen['replay'], FOLLOWER_STATE)}
    return [f'## A character the model never saw: {unseen["glyph"]} (`{character}`)', '',
            'Task from the input, skill from the model: one non-expert trial of a character '
            f'absent from training, translated by {" and by the ".join(translations)} '
            f'(`{GENERATED}`: the paper\'s GAN; `{EXPERT_HAND}`: each stroke written again with '
            'the training experts\' hand, translators/expert_hand.py) and written by the '
            f'follower from the {unseen["replayed"]} translation (--unseen-translator); one trial '
            'each: for the mean over the held-out set, run `transfer`.', '', '```',
            format_table(table, title=f'Table II on {character}'), '```', '',
            *paired_lines,
            *calligraphy_table(paths, figures, f'unseen_{character}_'), '',
            *_unseen_card(character, unseen['glyph'], motions, list(translations), figures)]


def _unseen_card(character: str, glyph: str, motions: dict, labels: list, figures: Path) -> list[str]:
    """The unseen character's skill card (evaluation/, measured from the leader motions
    alone): its non-expert trial, each translation (`labels`) and the first counterpart as the
    reference; figures/skill_card_<character>.png, the figure a teacher reads."""
    from mo2mo_ros.evaluation import format_card, skill_card
    from mo2mo_ros.evaluation.plot import plot_card
    if not motions['counterparts']:
        return []
    card = skill_card({'non-expert': [motions['non-expert']],
                       **{label: [motions[label]] for label in labels},
                       'counterpart': [motions['counterparts'][0]]},
                      character, reference_label='counterpart')
    name = f'skill_card_{character}.png'
    plot_card(card, figures / name, title=f'{character}: non-expert, translation, counterpart')
    return [f'### Skill card of {glyph}', '',
            'Measured from the motions alone (docs/skill_card.md): the ending recognised at each '
            'lift against the character\'s, contacts, hesitations, blots, pressure shape, '
            'duration, smoothness; the counterpart is the reference of the versus columns.', '',
            format_card(card), '', f'![skill card](figures/{name})', '']


def _paired_unseen(out: Path, character: str, motions: dict, labels: list,
                   model: Path) -> list[str]:
    """The unseen character's translations (`labels`) against the counterpart of its non-expert
    trial (transfer.score_trials): ratio r to the non-expert's distance, the floor (the second
    counterpart) and the share of the gap closed; writes dtw_table_paired_<character>.json."""
    from mo2mo_ros.translators.gan.translate import Translator
    from mo2mo_ros.tools.scoring import (FLOOR, FLOOR_AS_WRITTEN, FLOOR_MEANING, candidate_floors,
                                         gap_closed, score_trials)
    if not motions['counterparts']:
        return []
    non_expert, own = motions['non-expert'], motions['counterparts']
    config = Translator.load(model).config
    table, = score_trials({}, [], [non_expert], 100.0, config,
                          extra={label: motions[label] for label in labels},
                          counterparts={non_expert.labels['bag']: own})['paired']
    (out / f'dtw_table_paired_{character}.json').write_text(json.dumps(table, indent=1))
    axes = AXES
    ratios = table['ratios']

    def row(label, values):
        # a floor not below 1 leaves no gap to close (gap_closed is NaN): said, not printed 'nan'
        return f'| {label} | ' + ' | '.join(
            'no gap (floor >= 1)' if math.isnan(values[a]) else f'{values[a]:.2f}'
            for a in axes) + ' |'
    lines = ['Against the counterpart of this non-expert trial (the expert writing its very '
             'task: placement and size), r = d(candidate, counterpart) / d(non-expert, '
             'counterpart); the floor is a second counterpart (another jitter seed), gap closed '
             f'= (1 - r) / (1 - floor); {FLOOR_MEANING}:', '',
             '| | ' + ' | '.join(AXIS_LABELS[a] for a in axes) + ' |', '|---|' + '---|' * len(axes),
             *(row(f'r, {label}', ratios[label]) for label in labels)]
    if FLOOR in ratios:
        lines += [row('r, second counterpart (floor, on the input\'s timeline)', ratios[FLOOR]),
                  row('r, second counterpart as written', ratios[FLOOR_AS_WRITTEN])]
        # each against the floor of its own timeline (scoring.candidate_floors, transfer's): the
        # GAN keeps the input's, the expert hand writes on the expert's
        floors = candidate_floors(config)
        lines += [row(f'**gap closed, {label}**', {a: gap_closed(ratios[label][a],
                                                                 ratios[floors[label]][a])
                                                   for a in axes}) for label in labels]
    return lines + ['']


# ----------------------------------------------------------------------------------------------

def build_parser() -> argparse.ArgumentParser:
    # prog: the program's name as called (demo, or `mo2mo demo`: cli/verbs/tools.py)
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--output-dir', default='output/demo', help='default: %(default)s')
    parser.add_argument('--character', default='ei', help='default: %(default)s (永)')
    parser.add_argument('--expert-trials', type=int, default=3, help='paper: %(default)s')
    parser.add_argument('--non-expert-trials', type=int, default=6, help='paper: %(default)s')
    parser.add_argument('--epochs', type=int, help='GAN epochs (default: config/gan.yaml)')
    parser.add_argument('--epochs-decay', type=int, help='GAN decay epochs (default: config)')
    parser.add_argument('--gan-config', help='GAN YAML (default: config/gan.yaml)')
    parser.add_argument('--domain-id', type=int,
                        help='ROS_DOMAIN_ID of the graph (default: $ROS_DOMAIN_ID if set, else a '
                             'random private one, so two demos on a machine never mix)')
    parser.add_argument('--separate-processes', action='store_true',
                        help='run each node of the robot loop in its own process instead of '
                             'composed in one robot_loop process')
    parser.add_argument('--live-view', action='store_true',
                        help='watch in Foxglove: ws://127.0.0.1:8765 (config/live_view.yaml)')
    parser.add_argument('--unseen', default='心',
                        help="after the protocol, translate and replay a character absent from "
                             "training (default: %(default)s; 'none' to skip)")
    parser.add_argument('--unseen-translator', choices=[v[1] for v in UNSEEN_TRANSLATORS.values()],
                        default=DEFAULT_TRANSLATOR,
                        help='whose translation of the unseen character the follower writes '
                             '(both are scored; default: %(default)s, which closes more of the '
                             'gap on thirty held-out characters; the held-out Table II stays '
                             'the paper\'s GAN)')
    parser.add_argument('--redo', nargs='+', choices=STEPS, default=[],
                        help='redo these steps even if their results exist')
    return parser


def main(argv: list[str] | None = None) -> int:
    from mo2mo_ros.tools.train import strip_ros_args   # (torch: not before --help)
    argv = strip_ros_args(list(sys.argv[1:] if argv is None else argv))
    args = build_parser().parse_args(argv)
    if args.expert_trials < 2 or args.non_expert_trials < 2:
        print('demo: need at least 2 trials per skill (one is held out)', file=sys.stderr)
        return 2
    out = Path(args.output_dir).resolve()
    out.mkdir(parents=True, exist_ok=True)
    trials = protocol(args.character, args.expert_trials, args.non_expert_trials)
    redo = set(args.redo)
    # a redone step invalidates everything after it
    for step in STEPS:
        if step in redo:
            redo.update(STEPS[STEPS.index(step):])
            break
    t_start = time.monotonic()
    config_dir = CONFIG_DIR
    timings = {}
    with console(args.domain_id, 'mo2mo_demo', ros_signal_handlers=False) as client:
        try:
            with Graph(out, config_dir, separate=args.separate_processes,
                       live_view=args.live_view, say=log) as graph:
                client.wait_ready(graph)
                t = time.monotonic()
                if record_trials(client, trials, out / 'bags', 'record' in redo):
                    redo.update(STEPS[STEPS.index('train'):])   # new data: everything after it
                timings['record'] = time.monotonic() - t
                t = time.monotonic()
                client.pause_simulation(True)
                model, trained = train_model(out, trials, args.epochs, args.epochs_decay,
                                             args.gan_config, 'train' in redo)
                hand = fit_expert_hand(out, trials, trained or 'train' in redo)
                if trained:
                    redo.update(STEPS[STEPS.index('translate'):])
                timings['train'] = time.monotonic() - t
                heldout = next(t for t in reversed(trials) if t.skill == NON_EXPERT)
                t = time.monotonic()
                generated = translate_heldout(client, out, heldout, model, 'translate' in redo)
                client.pause_simulation(False)
                timings['translate'] = time.monotonic() - t
                t = time.monotonic()
                replay_bag = replay_translation(client, out, generated, 'replay' in redo)
                timings['replay'] = time.monotonic() - t
                t = time.monotonic()
                models = {GENERATED: model, **({EXPERT_HAND: hand} if hand else {})}
                replayed = next(label for label, (_, name) in UNSEEN_TRANSLATORS.items()
                                if name == args.unseen_translator)
                if replayed not in models:
                    log(f'unseen: no {replayed} model: the follower writes the GAN\'s')
                    replayed = GENERATED
                unseen = (None if args.unseen == 'none' else
                          unseen_character(client, out, args.unseen, models, replayed,
                                           'unseen' in redo))
                timings['unseen'] = time.monotonic() - t
            t = time.monotonic()
            report = write_report(out, trials, generated, replay_bag, model, argv, unseen)
            timings['report'] = time.monotonic() - t
        except KeyboardInterrupt:
            log('interrupted: finished steps are kept (a trial or replay cut short is labelled '
                'so and done again); run the same command to resume')
            return 130
        except (RuntimeError, TimeoutError, LoopStalled, subprocess.CalledProcessError, BagError) as error:
            log(f'failed: {error}')
            return 1
    total = time.monotonic() - t_start
    timings['total'] = total
    (out / 'timings.json').write_text(json.dumps(timings, indent=1))
    log(f'done in {total / 60:.1f} min: {report}')
    print((out / 'dtw_table.txt').read_text())
    return 0


if __name__ == '__main__':
    sys.exit(main())
