# Stroke descriptions of the characters the synthetic operator writes (mo2mo_ros.characters).
#
# Coordinates: a normalised box [0, 1] x [0, 1], x to the right, y UP (the robot frame's x/y, not
# image rows). plan_writing() maps the box centre (0.5, 0.5) onto the character origin and the box
# side onto `size` metres, so the shapes here carry no units.
#
# Each stroke, in stroke order:
#   name       : what the stroke is called (Japanese calligraphy names, romanised)
#   techniques : the 永字八法 ("eight principles of 永") techniques the stroke contains, for 永 only
#   points     : control points the brush passes through. Between corners they are joined by a
#                smooth (centripetal Catmull-Rom) spline; a two-point piece is a straight line.
#   corners    : indices into `points` where the stroke turns sharply (orei / tenchi: the writer
#                slows down and re-presses there). The spline restarts at each corner.
#   ending     : how the stroke ends, the skill the paper looks for:
#                  tome  - stop: the brush halts, presses, then lifts straight up
#                  hane  - flick: the last piece (after the last corner) is the hook, drawn with a
#                          quick flick that lifts the brush while it moves
#                  harai - sweep: the brush keeps moving while the force tapers off to nothing
#   pressure   : nominal relative pressure along the stroke, [u, p] pairs with u the normalised arc
#                length (0 start, 1 end) and p relative to the writer's pressure level (1 = level).
#                The expert follows this shape; the non-expert flattens it (operator_profiles.yaml,
#                pressure.shape_gain). The ending behaviour (press at tome, taper at harai) is
#                applied on top by the profile, so these shapes describe only the body of a stroke.

characters:
  ei:
    glyph: "永"
    description: >
      "Eternity": its five strokes contain the eight basic techniques of kaisho (永字八法), which
      is why calligraphy practice starts with it. The training character.
    strokes:
      - name: ten
        techniques: [側]   # soku: the dot
        points: [[0.43, 0.95], [0.47, 0.91], [0.51, 0.86]]
        corners: []
        ending: tome
        pressure: [[0.0, 0.4], [0.5, 0.9], [1.0, 1.15]]    # the dot widens as it is pressed in
      - name: yoko-tate-hane
        techniques: [勒, 努, 趯]   # roku horizontal, do vertical, teki hook
        points: [[0.31, 0.75], [0.41, 0.765], [0.51, 0.78], [0.515, 0.45], [0.51, 0.10], [0.42, 0.17]]
        corners: [2, 4]               # turn from yoko into tate, and tate into the hook
        ending: hane
        pressure: [[0.0, 0.9], [0.2, 0.8], [0.26, 1.2], [0.35, 1.0], [0.8, 1.05], [0.9, 1.2], [1.0, 0.9]]
      - name: yoko-hidari-harai
        techniques: [策, 掠]   # saku rising stroke, ryaku long left-falling sweep
        points: [[0.13, 0.53], [0.25, 0.565], [0.37, 0.60], [0.27, 0.45], [0.17, 0.33], [0.07, 0.24]]
        corners: [2]
        ending: harai
        pressure: [[0.0, 0.8], [0.3, 0.9], [0.38, 1.25], [0.5, 1.0], [1.0, 0.9]]
      - name: tan-hidari-harai      # short left sweep on the right
        techniques: [啄]   # taku: short, quick left-falling stroke ("pecking")
        points: [[0.80, 0.67], [0.70, 0.59], [0.59, 0.53]]
        corners: []
        ending: harai
        pressure: [[0.0, 1.2], [0.3, 1.0], [1.0, 0.9]]
      - name: migi-harai
        techniques: [磔]   # taku: right-falling sweep, pressed then swept out flat
        points: [[0.58, 0.52], [0.67, 0.39], [0.77, 0.25], [0.87, 0.15], [0.96, 0.11]]
        corners: []
        ending: harai
        pressure: [[0.0, 0.6], [0.4, 1.0], [0.75, 1.35], [1.0, 1.1]]   # thickens before the sweep

  ju:
    glyph: "十"
    description: '"Ten": one yoko and one tate, both with tome. Held-out evaluation character.'
    strokes:
      - name: yoko
        points: [[0.10, 0.57], [0.50, 0.59], [0.90, 0.62]]
        corners: []
        ending: tome
        pressure: [[0.0, 1.1], [0.2, 0.9], [0.8, 0.95], [1.0, 1.2]]
      - name: tate
        points: [[0.50, 0.92], [0.505, 0.50], [0.50, 0.07]]
        corners: []
        ending: tome
        pressure: [[0.0, 1.1], [0.2, 0.95], [0.85, 1.0], [1.0, 1.2]]

  dai:
    glyph: "大"
    description: >
      "Big": yoko with tome, then a long left sweep and a right sweep (both harai). Held-out
      evaluation character that exercises harai more than 永.
    strokes:
      - name: yoko
        points: [[0.12, 0.62], [0.50, 0.64], [0.88, 0.67]]
        corners: []
        ending: tome
        pressure: [[0.0, 1.1], [0.2, 0.9], [0.8, 0.95], [1.0, 1.2]]
      - name: hidari-harai
        points: [[0.50, 0.93], [0.49, 0.65], [0.40, 0.40], [0.26, 0.22], [0.09, 0.09]]
        corners: []
        ending: harai
        pressure: [[0.0, 1.0], [0.4, 1.1], [1.0, 0.9]]
      - name: migi-harai
        points: [[0.51, 0.56], [0.62, 0.40], [0.75, 0.24], [0.86, 0.14], [0.95, 0.10]]
        corners: []
        ending: harai
        pressure: [[0.0, 0.6], [0.4, 1.0], [0.75, 1.35], [1.0, 1.1]]
