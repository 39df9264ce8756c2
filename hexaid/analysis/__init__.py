"""hexaid.analysis"""
