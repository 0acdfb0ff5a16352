# ros2 run mo2mo_ros translator --ros-args --params-file config/translator.yaml
/**/translator:
  ros__parameters:
    model: ''                    # safetensors checkpoint from `train`; '' = requests name one
    output_dir: output/translations  # translated bags are confined to this folder
    topic: /motion/leader        # leader trajectory topic read and written
    device: cpu                  # cpu | cuda
    max_duration: 3600.0         # [s] longer recordings are refused before they are read
    threads: 1                   # torch CPU threads (2 ran 7-9x slower on a busy 2-core machine)
