# Sum-to-one weights, solved exactly by a cutting-plane LP.
name: cutting_plane
