"""Videos of trained policies: ``rendering`` (MuJoCo frames of policy rollouts to MP4 or
GIF, headless). It reads run directories, so it sits above the runner; the plots it
shares nothing with are in :mod:`mjxreward.viz`, below it."""
