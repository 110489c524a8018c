"""LANav: navigation policies whose memory is linear attention.

Layout (one idea per file):
    lanav.ops        chunked / recurrent kernels (gated delta rule, linear attention) + naive references
    lanav.layers     token mixers built on the ops (attention, linear attention, DeltaNet, Gated DeltaNet, WSLA)
    lanav.backbones  the six policy backbones behind one interface, and their cost accounting
    lanav.sim        the embedded OVON benchmark (procedural homes, renderer, episodes, experts, envs)
    lanav.encoders   frozen image / text encoders (SigLIP, offline MiniLM + CNN)
    lanav.policy     the LANav policy (eq. 3-6): fusion, backbone, action and critic heads
    lanav.train      DAgger, PPO, rollouts, checkpoints, distributed
    lanav.eval       evaluation and the paper's analyses
    lanav.bench      benchmarks behind `lanav bench`
"""

__version__ = "0.1.0"
