"""Cloud base height from two sky cameras (seed chapter 5), the ``height`` stage.

- :mod:`skycast.height.pseudo_camera`: pseudo-cameras, eqs. 5.2-5.9, and the automatic choice
  of view direction and field of view;
- :mod:`skycast.height.rectify`: column-wise rectification and pseudo-images, Algorithms 2-4;
- :mod:`skycast.height.ncc`: the 41 x 41 NCC score volume inside the physical height band;
- :mod:`skycast.height.dp`: scanline dynamic programming, Algorithm 5;
- :mod:`skycast.height.filters`: segment filter of section 5.4.1;
- :mod:`skycast.height.triangulate`: Hartley-Sturm optimal and mid-point triangulation;
- :mod:`skycast.height.dense`, :mod:`skycast.height.sgbm`, :mod:`skycast.height.gpm`: the
  methods (``dp``, ``sgbm``, ``gpm``) registered in :mod:`skycast.height.interface`;
- :mod:`skycast.height.layers`: table 5.1 percentiles and two-layer separation;
- :mod:`skycast.height.ceilometer`: the comparison with a ceilometer (table 5.1);
- :mod:`skycast.height.pair_config`: the stereo pair file (cameras, poses, calibrations,
  images).
"""
