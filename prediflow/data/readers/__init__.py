"""Readers that turn recordings into :class:`~prediflow.data.trial.Trial` lists (split set).

Every reader is a plain function returning ``list[Trial]``, one module each;
``conf/data/<name>.yaml`` names one as
``source: {_target_: prediflow.data.readers.<module>.read_<module>}``.
What each one gives (see ``docs/data.md`` for the details and licences):

- :func:`prediflow.data.readers.npz.read_npz`: a directory in the prediflow Trial format (your own
  HRC recordings).
- :func:`prediflow.data.readers.handover.read_handover`: the human-human handover pickles (ZED
  BODY_34, 30 Hz, research-only). The receiver is the predicted human; the giver's upper body fills
  the ``robot`` slot.
- :func:`prediflow.data.readers.bvh.read_bvh`: Biovision BVH mocap (e.g. CMU subject 131), by
  forward kinematics (the format: :mod:`prediflow.data.readers.bvh_format`).
- :func:`prediflow.data.readers.kth.read_kth`: the single public KTH handover sample (OptiTrack
  CSV, 120 Hz).

Each module declares its ``SOURCE_VERSION`` (see :func:`prediflow.data.catalog.source_version`).
Until issue #18 the readers lived in one module, ``prediflow.data.sources``; configs that name
them there still work through :data:`prediflow.data.catalog.MOVED_SOURCES`.
"""
