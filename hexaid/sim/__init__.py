"""hexaid.sim"""
