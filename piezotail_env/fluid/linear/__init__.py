"""The linear (frozen-wake) UVLM: operators and their on-disk cache (:mod:`.operators`)."""
