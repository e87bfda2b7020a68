"""The commands: ``sepjax``'s subcommands, one module each, above the physics core
(sepjax/) and the outputs (sepjax/output/). ``common`` holds what they and
``python -m optimize`` share."""
