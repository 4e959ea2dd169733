from maac_sb3.maac.buffers import MAACReplayBuffer
from maac_sb3.maac.maac import MAAC
from maac_sb3.maac.policies import MAACPolicy

MlpPolicy = MAACPolicy

__all__ = ["MAAC", "MAACPolicy", "MAACReplayBuffer", "MlpPolicy"]
