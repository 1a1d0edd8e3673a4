# Ray cluster launcher config for machines you already have (provider: local). Replace the IPs and the SSH user;
# every machine needs Ubuntu-like Linux with Python >= 3.11 and SSH access with the key below.
#   ray get-auth-token --generate      # once: the cluster's token, ~/.ray/auth_token, copied to every node below
#   ray up cluster/onprem.yaml
#   ray dashboard cluster/onprem.yaml  # forwards the head's 127.0.0.1:8265 to this machine over SSH
#   RAY_ADDRESS=http://127.0.0.1:8265 make sweep CONFIG=paper OUT=/shared/or/head/absolute/path
cluster_name: coevo-onprem

provider:
  type: local
  head_ip: HEAD_PRIVATE_IP           # e.g. 10.0.0.10
  worker_ips: [WORKER_1_PRIVATE_IP, WORKER_2_PRIVATE_IP]

auth:
  ssh_user: YOUR_USER
  ssh_private_key: ~/.ssh/id_ed25519

# The checkout (this repository) and the cluster's token go to every node.
file_mounts:
  ~/coevo: .
  ~/.ray/auth_token: ~/.ray/auth_token
rsync_exclude: [.venv, .git, results, "**/__pycache__"]

initialization_commands: []
# coevo installed exactly as the Makefile installs it (CPU torch first, then the pinned package), then checked.
setup_commands:
  - cd ~/coevo && make install
  - ~/coevo/.venv/bin/python -c "import ray, torch; assert ray.__version__ == '2.60.0' and torch.__version__.split('+')[0] == '2.13.0', (ray.__version__, torch.__version__)"
head_setup_commands: []
worker_setup_commands: []

# Token authentication on every node; the dashboard and job API on the head's 127.0.0.1 only (`ray dashboard`).
head_start_ray_commands:
  - ~/coevo/.venv/bin/ray stop
  - export PATH=$HOME/coevo/.venv/bin:$PATH RAY_AUTH_MODE=token && ulimit -n 65536 && ray start --head --port=6379 --dashboard-host=127.0.0.1 --autoscaling-config=~/ray_bootstrap_config.yaml --disable-usage-stats
worker_start_ray_commands:
  - ~/coevo/.venv/bin/ray stop
  - export PATH=$HOME/coevo/.venv/bin:$PATH RAY_AUTH_MODE=token && ulimit -n 65536 && ray start --address=$RAY_HEAD_IP:6379 --disable-usage-stats
