"""hexaid.dob"""
