# Transfer evaluation (mo2mo_ros.tools.transfer): does the translation hold on tasks never trained?
# Characters are named as the operator names them: a characters.yaml key, a glyph or uXXXX
# (KanjiVG). The held-out set shares no glyph with the training set (a test checks it), and the
# evaluation seeds are disjoint from the training seeds, so nothing scored here was seen in
# training or while tuning.
training_characters: [ei]
held_out_characters: [心, 木, 山, 右, 川, 女, 火, 力, 子, 文]
training_seeds:
  expert: [1, 2, 3]
  non_expert: [101, 102, 103, 104, 105, 106]
evaluation_seeds:                   # per character
  expert: [9001, 9002]
  non_expert: [9101, 9102]
