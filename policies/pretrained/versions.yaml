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
git_commit: acbefd6af9f4d5ebea619883e0647ffeaaed64f5
command: /work/main/wheelnav/cli.py train --config train/configs/residual_ppo_turncap.yaml
  --out /work/runs/run7 --no-progress
