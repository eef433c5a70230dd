"""Views of trees, logs and codes for other tools: the JSON Schema of the tree format
(:mod:`.schema`), the result-code reference (:mod:`.result_codes`), BT.CPP v4 XML
(:mod:`.btcpp`) and Groot2's ``.btlog`` replay file (:mod:`.btlog`)."""
