"""hexaid.ident"""
