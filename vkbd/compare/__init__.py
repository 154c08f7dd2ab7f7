"""Keyboard comparisons (`vkbd compare`): is keyboard B better than A for people?

Every keyboard types the same phrases with the same per-phrase random streams (common random numbers),
so the difference on a phrase is the keyboards', not the noise draw's; differences are summarised with a
paired bootstrap over phrases and turned into one verdict line per keyboard.
"""
