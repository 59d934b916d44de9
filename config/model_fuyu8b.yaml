# MoRE on the full fuyu-8b backbone (the paper's), loaded from a local directory with its
# config.json, weights and tokenizer; nothing is downloaded. Put a copy of adept/fuyu-8b at
# backbone_dir (or point backbone_dir at one). The sizes below are fuyu-8b's; the directory's
# config.json is what the model is built from. `more-ros train --config` takes a train config
# whose model_config names this file.
more_model:
  ros__parameters:
    variant: more
    hidden_size: 4096
    num_layers: 36
    num_heads: 64
    intermediate_size: 16384
    image_size: 240          # paper: 240x240 -> 64 patches of 30x30
    patch_size: 30
    max_text_tokens: 48
    rope_theta: 25000.0
    init_std: 0.02
    backbone_seed: 0
    backbone_dir: models/fuyu-8b   # relative to the working directory
    num_experts: 8
    top_k: 2
    lora_rank: 8
    lora_alpha: 16.0
    router_init_std: 0.02
