# The embedded small MoRE model (ModelConfig defaults): a Fuyu-architecture decoder
# sized to train on 2 CPU cores. Its frozen backbone is regenerated from backbone_seed.
more_model:
  ros__parameters:
    variant: more            # more | dense ("w/o MoE") | full (QUART-like full fine-tuning)
    hidden_size: 256
    num_layers: 2
    num_heads: 4
    intermediate_size: 1024
    image_size: 120          # 120x120 -> 64 patches of 15x15 (paper: 240 / 30)
    patch_size: 15
    max_text_tokens: 24      # word tokens (suite instructions are 8-16); longer ones are truncated with a warning
    rope_theta: 25000.0
    init_std: 0.02
    backbone_seed: 0
    backbone_dir: ""
    num_experts: 8           # MixLoRA's common defaults: 8 experts, top-2 (the paper's expert design)
    top_k: 2
    lora_rank: 8
    lora_alpha: 16.0
    router_init_std: 0.02
    # No pretrained small backbone can be downloaded, so the random frozen one gets a trained
    # image projection and output head (measured: conservative/invalid losses 0.12 -> 0.02).
    extra_trainable: [model.vision_embed_tokens, lm_head]
