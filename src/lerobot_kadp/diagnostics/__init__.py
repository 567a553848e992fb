"""Probes that tell two explanations of a failure apart, run as ``kadp-diagnose <probe>``.

Each module has a ``main(argv)``; :data:`lerobot_kadp.cli.diagnose.PROBES` names them. What
they found is written up in ``docs/notes/``.
"""
