python: 3.11.7
platform: Linux-6.18.44-fc-v5701-x86_64-with-glibc2.36
numpy: 2.4.6
torch: 2.13.0+cpu
stable_baselines3: 2.9.2
gymnasium: 1.4.0
pybullet: 3.2.7
scipy: 1.17.1
onnx: 1.24.0
onnxruntime: 1.32.0
git_commit: e17f98904337f02c8999dc267558415a48dd7731
command: .venv/bin/wheelnav train --config train/configs/residual_ppo_nearhole.yaml
  --out /work/runs/run8
