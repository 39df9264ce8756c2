"""hexaid.report"""
