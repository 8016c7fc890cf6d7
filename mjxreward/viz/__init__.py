"""Figures and videos: ``plots`` (learning curves, paths, reward terms; matplotlib, no
display needed) and ``rendering`` (MuJoCo frames of policy rollouts to MP4 or GIF)."""
