# ros2 run mo2mo_ros translator --ros-args --params-file config/translator.yaml
/**/translator:
  ros__parameters:
    model: ''                    # safetensors checkpoint from `train`; '' = requests name one
    output_dir: output/translations  # translated bags are confined to this folder
    topic: motion/leader         # leader trajectory topic read and written; relative: this namespace's
    device: cpu                  # cpu | cuda
    max_duration: 600.0          # [s] a longer recording is refused as it is read (ceiling 1800)
    max_messages: 1200000        # a recording with more messages on topic is refused as it is read (ceiling 2000000)
    max_input_size: 1000.0       # [MB] a bag larger on disk is refused before it is read (ceiling 4000)
    threads: 1                   # torch CPU threads (2 ran 7-9x slower on a busy 2-core machine)
