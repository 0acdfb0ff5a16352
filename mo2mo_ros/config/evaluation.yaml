# Transfer evaluation (mo2mo_ros.tools.transfer): does the translation hold on tasks never trained?
# Characters are named as the operator names them: a characters.yaml key, a glyph or uXXXX
# (KanjiVG). The held-out set shares no glyph, nor any KanjiVG component, with the training set
# (load_evaluation_config refuses it); the evaluation seeds are disjoint from the training seeds
# and from bench/bench_transfer.py's tuning seeds, so no trial scored here was seen in training or
# while tuning. Targets are judged on characters never tuned on either (issue 18): the bench
# tunes on tuning_characters by default (until 2026-12-17 it tuned on the held-out ones, with
# other seeds), none of them in the training or held-out set and none sharing a component with
# the held-out set (load_evaluation_config checks).
# 永 and four more of its basic strokes' characters; with C characters the model trains 1/C of
# gan.yaml's epochs (transfer.epochs_for). Trained on 永 alone, the lateral force of unseen
# characters came out worse than the non-expert's (docs/results/2026-12-15-transfer-variants-stand-in.md).
training_characters: [ei, 水, 大, 日, 土]
# Thirty held-out characters (issue 28: >= 30, the interval printed): the first ten since 2026-12-15,
# twenty grade-1 kanji since 2026-12-18 (docs/results/2026-12-18-issue-18-targets.md); recorded
# headless (control/headless.py) the whole set takes minutes.
held_out_characters: [心, 木, 山, 右, 川, 女, 火, 力, 子, 文, 円, 下, 九, 五, 口, 左, 三, 四, 七, 十,
                      出, 上, 正, 生, 夕, 千, 中, 二, 入, 八]
training_seeds:
  expert: [1, 2, 3]
  non_expert: [101, 102, 103, 104, 105, 106]
evaluation_seeds:                   # per character
  expert: [9001, 9002]
  non_expert: [9101, 9102]
counterpart_seeds: [1, 2]           # jitter seeds of each evaluation non-expert trial's
                                    # counterparts: the first the reference, the second the floor
tuning_characters: [手, 人, 目, 月, 王, 小]
