# A fresh evaluation set (2026-12-22, session 16): thirty characters sharing no component with
# the training, the tuning or the earlier thirty held-out characters, never scored before.
training_characters: [ei, 水, 大, 日, 土]
held_out_characters: [竹, 糸, 耳, 田, 工, 才, 弓, 毛, 父, 母, 反, 友, 化, 予, 乙, 了, 刀, 又, 士, 羊, 米, 舟, 己, 牛, 欠, 氏, 片, 皮, 示, 身]
training_seeds:
  expert: [1, 2, 3]
  non_expert: [101, 102, 103, 104, 105, 106]
evaluation_seeds:
  expert: [9311, 9312]
  non_expert: [9301, 9302]
counterpart_seeds: [1, 2]
tuning_characters: [手, 人, 目, 月, 王, 小]
