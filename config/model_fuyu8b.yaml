# fuyu-8b backbone from a LOCAL directory (config.json, weights, tokenizer); nothing is
# downloaded. Set backbone_dir to it. Sizes below document fuyu-8b; the directory's
# config.json is what the model is built from.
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
    backbone_dir: /path/to/local/fuyu-8b
    num_experts: 8
    top_k: 2
    lora_rank: 8
    lora_alpha: 16.0
    router_init_std: 0.02
